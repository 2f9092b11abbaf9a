# @package _global_
# PPO-Saute (Sootla et al. 2022): PPO on the Saute-augmented env (safecrl/safety/saute.py).
display_name: PPO-Saute
defaults:
  - ppo
  - override /safety_mechanism: saute
  - override /continual_mechanism: none
  - _self_
