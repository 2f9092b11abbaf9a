# @package _global_
# Experience Replay: PPO + a 5M-transition reservoir, 50/50 minibatches (safecrl/continual/replay.py).
display_name: Exp. Replay
defaults:
  - ppo
  - override /safety_mechanism: none
  - override /continual_mechanism: replay
  - _self_

checkpoint:
  keep_task_ends: false  # a replay checkpoint holds the reservoir (100-460 B a transition, GBs at 5M)
