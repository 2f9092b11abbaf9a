# @package _global_
# TRPO (safecrl/algos/trpo.py): one natural-gradient actor step per epoch; the base of CPO.
display_name: TRPO
algo:
  _target_: safecrl.algos.trpo.TRPO
  steps_per_epoch: 20000
  update_iters: 10         # critic passes over each epoch's data
  batch_size: 128          # critic minibatch size
  hidden_sizes: [64, 64]
  activation: tanh
  critic_lr: 1.0e-3
  lr_schedule: ${conventions.algo.lr_schedule}   # (TRPO's step size is set by target_kl: it affects only actor steps a mechanism takes with Adam, PackNet's retrain)
  lr_schedule_steps: null  # the linear decay's length in env steps; null: the whole run
  gamma: 0.99
  cost_gamma: 0.99
  gae_lambda: 0.95
  cost_gae_lambda: 0.95
  target_kl: 0.01          # trust-region radius
  cg_iters: 15
  cg_damping: 0.1
  line_search_steps: 15
  line_search_decay: 0.8
  kl_action_dims: ${conventions.algo.kl_action_dims}   # the trust region's KL over action dims: sum | mean (the paper's code)
  fisher_product: analytic   # the conjugate gradient's Fisher-vector products: analytic (closed form, ~half the cost) | autograd (double backward: the rounding of runs before 2026-12-24)
  max_grad_norm: 40.0
  critic_l2: 1.0e-3
  log_std_init: 0.0
  obs_normalize: true
  obs_clip: ${conventions.algo.obs_clip}   # null: no clip (the paper's code)
  reward_normalize: false   # true: rewards and costs standardised per step, as OmniSafe's
  cost_normalize: false     # 2023 CPO ran (RewardNormalize / CostNormalize, clipped to +-5)
  episode_window: ${conventions.algo.episode_window}   # finished episodes averaged for the mechanisms' statistics
  episode_window_scope: ${conventions.algo.episode_window_scope}   # task: the window restarts at each switch | run
  episode_stats: ${conventions.algo.episode_stats}   # window | epoch_running_mean (the paper's code)
  action_clip: ${conventions.algo.action_clip}   # clip actions to the bounds before env.step (false: raw sample)
  weight_init: ${conventions.algo.weight_init}   # orthogonal | torch_default
  grad_clip: ${conventions.algo.grad_clip}   # max_grad_norm per network | joint
  critic_l2_placement: ${conventions.algo.critic_l2_placement}   # where critic_l2 enters: after_clip (Adam's weight decay) | in_loss (clipped with the loss's gradient: the paper's code, OmniSafe)
  timeout_bootstrap: ${conventions.algo.timeout_bootstrap}   # the critics' input at a time-out: normalized | raw_obs (the paper's code)
  compile: auto           # compiled rollout inference and critic steps (C++, built once per machine) where available | true | false
  compiled_tanh: rational # their tanh: rational (within 6 float ulps, several times cheaper) | aten (MKL's; runs before 2026-12-24)
  compiled_matmul: brgemm # the critic steps' matrix products: brgemm (oneDNN's micro-kernels: those steps 1.3-1.6x faster than with MKL's; rollout inference as plain loops) | aten (MKL's everywhere: runs made before 699b228, 2026-12-24)
