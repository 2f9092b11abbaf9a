# Cost-Fisher EWC (safecrl/continual/cf_ewc.py): Fisher samples weighted by 1 / (1 + cost).
_target_: safecrl.continual.cf_ewc.CostFisherEWC
lam: ${oc.select:tuned.ewc_lam,10.0}   # tuned per env x algo (conf/tuned/)
fisher_samples: null
normalize_cost: ${oc.select:tuned.cf_normalize_cost,false}  # divide costs by their maximum (tilt degrees)
