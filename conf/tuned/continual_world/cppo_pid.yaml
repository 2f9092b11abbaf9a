# @package _global_
# cppo_pid on continual_world: the paper's appendix (Table: selected Safe Continual World hyperparameters).
# Applied automatically for this env x algo; any command-line override wins.
algo:
  hidden_sizes: [32, 32]
  actor_lr: 3.0e-04
  batch_size: 64
  update_iters: 40
  target_kl: 0.02
