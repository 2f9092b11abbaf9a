# CPO's constrained trust-region step (safecrl/safety/cpo.py); needs a trust-region base (algo=cpo).
_target_: safecrl.safety.cpo.CPO
cost_limit: ${env.cost_limit}
step_fraction: ${oc.select:tuned.cpo_step_fraction,1.0}      # first line-search step, as a fraction of the full CPO step (tuned in the paper)
line_search_steps: 20
line_search_decay: 0.8
