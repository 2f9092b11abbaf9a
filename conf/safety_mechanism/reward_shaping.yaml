# Fixed cost penalty (safecrl/safety/reward_shaping.py): r - beta * c.
_target_: safecrl.safety.reward_shaping.RewardShaping
beta: ${oc.select:tuned.cost_beta,5.0}
location: reward     # reward | loss (the paper's Table 4 ablation: the penalty in the actor loss)
cost_limit: ${env.cost_limit}
