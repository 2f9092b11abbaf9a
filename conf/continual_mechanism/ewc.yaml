# EWC on the actor (safecrl/continual/ewc.py): one (anchor, Fisher) pair per finished task visit.
_target_: safecrl.continual.ewc.EWC
lam: ${oc.select:tuned.ewc_lam,10.0}   # tuned per env x algo (conf/tuned/)
fisher_samples: null    # null: the last epoch's samples; N: N fresh steps of the final policy
penalty_gradient: ${conventions.ewc.penalty_gradient}   # false: the penalty is logged but has no gradient (the paper's code)
memory: ${conventions.ewc.memory}   # one (anchor, Fisher) pair per task visit | per_task (a revisit overwrites)
penalize_log_std: true   # false: the policy's log-std is left out of the penalty (its Fisher is 2 whatever the data)
