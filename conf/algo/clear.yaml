# @package _global_
# CLEAR (Rolnick et al. 2019): Experience Replay plus its behaviour cloning, policy KL to the stored
# behaviour policy and value cloning on the replayed samples (safecrl/continual/replay.py).
display_name: CLEAR
defaults:
  - exp_replay
  - _self_

continual_mechanism:
  policy_cloning: 0.01
  value_cloning: true
