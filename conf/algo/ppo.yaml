# @package _global_
# PPO (safecrl/algos/ppo.py) with the reference library's defaults.
# The other PPO presets start from this file and change only what differs.
display_name: PPO
algo:
  _target_: safecrl.algos.ppo.PPO
  steps_per_epoch: 20000   # env steps per policy update (summed over num_envs)
  update_iters: 40         # passes over each epoch's data
  batch_size: 64           # minibatch size
  hidden_sizes: [64, 64]   # actor and both critics
  activation: tanh
  actor_lr: 3.0e-4
  critic_lr: 3.0e-4
  lr_schedule: ${conventions.algo.lr_schedule}   # constant | linear (to 0 over the whole run, as the released code)
  lr_schedule_steps: null  # the linear decay's length in env steps; null: the whole run (a run over a protocol's first tasks sets the protocol's)
  gamma: 0.99
  cost_gamma: 0.99
  gae_lambda: 0.95
  cost_gae_lambda: 0.95
  clip: 0.2
  entropy_coef: 0.0
  target_kl: 0.02          # stop the update after a pass whose KL exceeds it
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
  compile: auto           # the compiled minibatch step (C++, built once per machine) where available | true | false
  compiled_tanh: rational # its tanh: rational (within 6 float ulps, several times cheaper) | aten (MKL's; runs before 2026-12-24)
  compiled_matmul: brgemm # the matrix products of the minibatch step and the KL check, and of rollout inference: brgemm (oneDNN's micro-kernels, 1.3-3x faster than MKL's; rollout inference as plain loops) | aten (MKL's everywhere: runs made before 699b228, 2026-12-24)
