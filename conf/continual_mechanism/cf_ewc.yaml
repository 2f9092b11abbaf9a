# Cost-Fisher EWC (safecrl/continual/cf_ewc.py): Fisher samples weighted by 1 / (1 + cost).
_target_: safecrl.continual.cf_ewc.CostFisherEWC
lam: ${oc.select:tuned.ewc_lam,10.0}   # tuned per env x algo (conf/tuned/)
fisher_samples: null
# weights 1 / (1 + c / cost_scale); null: raw costs (the paper); Safe Continual World: 90 degrees
cost_scale: ${conventions.cf_ewc.cost_scale}
penalty_gradient: ${conventions.ewc.penalty_gradient}   # false: the penalty is logged but has no gradient (the paper's code)
memory: ${conventions.ewc.memory}   # one (anchor, Fisher) pair per task visit | per_task (a revisit overwrites)
penalize_log_std: true   # false: the policy's log-std is left out of the penalty (its Fisher is 2 whatever the data)
