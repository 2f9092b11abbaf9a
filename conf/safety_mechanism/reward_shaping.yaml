# Fixed cost penalty (safecrl/safety/reward_shaping.py): r - beta * c.
_target_: safecrl.safety.reward_shaping.RewardShaping
beta: ${oc.select:tuned.cost_beta,5.0}
location: reward     # reward | loss (the paper's Table 4 ablation: the penalty in the actor loss)
# with location=loss: surrogate (beta * E[ratio * A_c], a penalty that acts) | released_constant
# (the released code's - beta * mean episode cost: a constant, no gradient; conventions=paper_code)
loss_term: ${conventions.reward_shaping.loss_term}
cost_limit: ${env.cost_limit}
