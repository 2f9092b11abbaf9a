# @package _global_
# CPPO-PID: PPO + the PID Lagrange multiplier (safecrl/safety/pid_lagrangian.py).
display_name: CPPO-PID
defaults:
  - ppo
  - override /safety_mechanism: pid_lagrangian
  - override /continual_mechanism: none
  - _self_
