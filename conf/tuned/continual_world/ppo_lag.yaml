# @package _global_
# ppo_lag on continual_world: the paper's appendix (Table: selected Safe Continual World hyperparameters).
# Applied automatically for this env x algo; any command-line override wins.
algo:
  hidden_sizes: [128, 128]
  actor_lr: 3.0e-04
  batch_size: 256
  update_iters: 40
  target_kl: 0.02
tuned:  # read by the mechanisms' configs, so other mechanism choices still compose
  lagrangian_lr: 0.032
