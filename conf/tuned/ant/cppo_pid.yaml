# @package _global_
# cppo_pid on ant: the paper's appendix (Table: selected Damaged Ant Velocity hyperparameters).
# Applied automatically for this env x algo; any command-line override wins.
algo:
  hidden_sizes: [128, 128]
  actor_lr: 3.0e-04
  batch_size: 256
  update_iters: 40
  target_kl: 0.02
