# @package _global_
# PPO+EWC: PPO + elastic weight consolidation (safecrl/continual/ewc.py).
display_name: PPO+EWC
defaults:
  - ppo
  - override /safety_mechanism: none
  - override /continual_mechanism: ewc
  - _self_
