# EWC on the actor (safecrl/continual/ewc.py): one (anchor, Fisher) pair per finished task visit.
_target_: safecrl.continual.ewc.EWC
lam: ${oc.select:tuned.ewc_lam,10.0}   # tuned per env x algo (conf/tuned/)
fisher_samples: null    # null: the last epoch's samples; N: N fresh steps of the final policy
