# Learned Lagrange multiplier (safecrl/safety/lagrangian.py), the reference library's defaults.
_target_: safecrl.safety.lagrangian.Lagrangian
cost_limit: ${env.cost_limit}
multiplier_init: 0.001
multiplier_lr: ${oc.select:tuned.lagrangian_lr,0.035}
multiplier_max: null   # optional upper bound on lambda
