# @package _global_
# ppo on continual_world: the paper's appendix (Table: selected Safe Continual World hyperparameters).
# Applied automatically for this env x algo; any command-line override wins.
algo:
  hidden_sizes: [32, 32]
  actor_lr: 3.0e-04
  batch_size: 128
  update_iters: 38
  target_kl: 0.02
