# @package _global_
# cf_ewc on continual_world: the paper's appendix (Table: selected Safe Continual World hyperparameters).
# Applied automatically for this env x algo; any command-line override wins.
algo:
  hidden_sizes: [128, 128]
  actor_lr: 3.0e-04
  batch_size: 64
  update_iters: 37
  target_kl: 0.02
tuned:  # read by the mechanisms' configs, so other mechanism choices still compose
  ewc_lam: 23.125
  cf_cost_scale: 90  # tilt degrees: a mug on its side weighs like a MuJoCo cost of 1
