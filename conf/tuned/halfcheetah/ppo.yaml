# @package _global_
# ppo on halfcheetah: the paper's appendix (Table: selected HalfCheetah hyperparameters).
# Applied automatically for this env x algo; any command-line override wins.
algo:
  hidden_sizes: [32, 32]
  actor_lr: 3.0e-04
  batch_size: 256
  update_iters: 44
  target_kl: 0.02
