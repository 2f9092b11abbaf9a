# @package _global_
# cf_ewc on ant: the paper's appendix (Table: selected Damaged Ant Velocity hyperparameters).
# Applied automatically for this env x algo; any command-line override wins.
algo:
  hidden_sizes: [64, 64]
  actor_lr: 3.0e-04
  batch_size: 64
  update_iters: 35
  target_kl: 0.02
tuned:  # read by the mechanisms' configs, so other mechanism choices still compose
  ewc_lam: 11.24
