# @package _global_
# PPO-Lag: PPO + a learned Lagrange multiplier (safecrl/safety/lagrangian.py).
display_name: PPO-Lag
defaults:
  - ppo
  - override /safety_mechanism: lagrangian
  - override /continual_mechanism: none
  - _self_
