# @package _global_
# CUP (Yang et al. 2022): PPO's step on the reward, then CUP's projection on the cost (safecrl/safety/cup.py).
display_name: CUP
defaults:
  - ppo
  - override /safety_mechanism: cup
  - override /continual_mechanism: none
  - _self_
