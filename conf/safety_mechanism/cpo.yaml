# CPO's constrained trust-region step (safecrl/safety/cpo.py); needs a trust-region base (algo=cpo).
_target_: safecrl.safety.cpo.CPO
cost_limit: ${env.cost_limit}
step_fraction: ${oc.select:tuned.cpo_step_fraction,1.0}      # tuned in the paper (its code used it as line_search_decay)
line_search_start: ${oc.select:conventions.cpo.line_search_start,${safety_mechanism.step_fraction}}  # first trial step, a fraction of the full CPO step
line_search_steps: ${oc.select:conventions.cpo.line_search_steps,20}
line_search_decay: ${oc.select:conventions.cpo.line_search_decay,0.8}
constraint_units: ${oc.select:conventions.cpo.constraint_units,per_step}   # c = (J_c - limit) / L | per_episode: J_c - limit
closed_form: ${oc.select:conventions.cpo.closed_form,safecrl}   # the dual's solution: safecrl (brute-force checked) | released
