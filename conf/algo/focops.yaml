# @package _global_
# FOCOPS (Zhang et al. 2020): PPO's base with its own first-order constrained actor loss (safecrl/safety/focops.py).
display_name: FOCOPS
defaults:
  - ppo
  - override /safety_mechanism: focops
  - override /continual_mechanism: none
  - _self_
