# @package _global_
# PPO+SI: PPO + Synaptic Intelligence (safecrl/continual/si.py); beyond the paper, untuned.
display_name: PPO+SI
defaults:
  - ppo
  - override /safety_mechanism: none
  - override /continual_mechanism: si
  - _self_
