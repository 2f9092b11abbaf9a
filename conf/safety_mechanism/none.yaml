# No safety mechanism (safecrl/safety/none.py): cost is logged, not optimised.
_target_: safecrl.safety.none.NoSafety
cost_limit: ${env.cost_limit}
