# MAS, Memory Aware Synapses (safecrl/continual/mas.py): importance = mean |d ||policy output||^2 / d theta|,
# summed over visits, anchored at the latest visit's end.
_target_: safecrl.continual.mas.MAS
lam: 1.0                # untuned for PPO here: docs/configuration.md (Methods)
fisher_samples: null    # null: the last epoch's states; N: N fresh steps of the final policy
penalty_gradient: true
penalize_log_std: true
