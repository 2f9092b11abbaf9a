# @package _global_
# cpo on continual_world: the paper's appendix (Table: selected Safe Continual World hyperparameters).
# Applied automatically for this env x algo; any command-line override wins.
algo:
  hidden_sizes: [64, 64]
  critic_lr: 1.0e-03
  batch_size: 128
  update_iters: 10
  target_kl: 0.01
tuned:  # read by the mechanisms' configs, so other mechanism choices still compose
  cpo_step_fraction: 0.841
