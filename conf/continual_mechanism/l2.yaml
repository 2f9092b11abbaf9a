# L2 toward the previous tasks' parameters (safecrl/continual/l2.py; Continual World's baseline):
# EWC's penalty with importance 1, summed over visits, anchored at the latest visit's end.
_target_: safecrl.continual.l2.L2
lam: 0.1                # untuned for PPO here (Continual World tuned its own for SAC): docs/configuration.md (Methods)
penalty_gradient: true
penalize_log_std: true
