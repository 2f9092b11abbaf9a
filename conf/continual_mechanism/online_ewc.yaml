# Online EWC (safecrl/continual/online_ewc.py): one running Fisher F <- gamma F + F_new, one anchor.
_target_: safecrl.continual.online_ewc.OnlineEWC
lam: ${oc.select:tuned.ewc_lam,10.0}   # tuned per env x algo (conf/tuned/)
gamma: 1.0
fisher_samples: null
penalty_gradient: ${conventions.ewc.penalty_gradient}   # false: the penalty is logged but has no gradient (the paper's code)
memory: ${conventions.ewc.memory}   # one (anchor, Fisher) pair per task visit | per_task (a revisit overwrites)
penalize_log_std: true   # false: the policy's log-std is left out of the penalty (its Fisher is 2 whatever the data)
