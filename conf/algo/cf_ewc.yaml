# @package _global_
# CF-EWC (the paper's Algorithm 2): PPO + EWC with a cost-weighted Fisher.
display_name: CF-EWC
defaults:
  - ppo
  - override /safety_mechanism: none
  - override /continual_mechanism: cf_ewc
  - _self_
