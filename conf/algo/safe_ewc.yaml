# @package _global_
# Safe EWC (the paper's Algorithm 1): PPO + reward r - 5c + EWC.
display_name: Safe EWC
defaults:
  - ppo
  - override /safety_mechanism: reward_shaping
  - override /continual_mechanism: ewc
  - _self_

tuned:
  cost_beta: 5.0   # Safe EWC's beta, on every env
