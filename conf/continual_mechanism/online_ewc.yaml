# Online EWC (safecrl/continual/online_ewc.py): one running Fisher F <- gamma F + F_new, one anchor.
_target_: safecrl.continual.online_ewc.OnlineEWC
lam: ${oc.select:tuned.ewc_lam,10.0}   # tuned per env x algo (conf/tuned/)
gamma: 1.0
fisher_samples: null
