# CPO's constrained trust-region step (safecrl/safety/cpo.py); needs a trust-region base (algo=cpo).
_target_: safecrl.safety.cpo.CPO
cost_limit: ${env.cost_limit}
step_fraction: ${oc.select:tuned.cpo_step_fraction,1.0}      # tuned in the paper (its code used it as line_search_decay)
line_search_start: ${conventions.cpo.line_search_start}  # first trial step, a fraction of the full CPO step
line_search_steps: ${conventions.cpo.line_search_steps}
line_search_decay: ${conventions.cpo.line_search_decay}
constraint_units: ${conventions.cpo.constraint_units}   # c = (J_c - limit) / L | per_episode: J_c - limit
closed_form: ${conventions.cpo.closed_form}   # the dual's solution: safecrl (brute-force checked) | released
