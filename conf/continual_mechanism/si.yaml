# SI, Synaptic Intelligence (safecrl/continual/si.py): importance = each parameter's share of the
# loss's decrease along the path it took in a visit, over its squared displacement; summed over
# visits, anchored at the latest visit's end.
_target_: safecrl.continual.si.SI
lam: ${oc.select:tuned.si_lam,1.0}   # untuned (a tuned file may set tuned.si_lam): lam / 2 is Zenke et al.'s c
xi: 0.1                 # damping of omega / (Delta^2 + xi), as Continual World's SI
penalty_gradient: true
penalize_log_std: true
