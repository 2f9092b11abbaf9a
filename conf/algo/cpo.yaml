# @package _global_
# CPO: TRPO base + the CPO trust-region step (safecrl/safety/cpo.py).
display_name: CPO
defaults:
  - trpo
  - override /safety_mechanism: cpo
  - override /continual_mechanism: none
  - _self_
