env:
  name: continual_world
  id: safecrl/SafeContinualWorld-v0
  task_kwarg: task
  max_episode_steps: 500
  cost_limit: 25
  nominal_task: null
task_sequence:
  tasks:
  - faucet-close
  - button-press
  - drawer-close
  - faucet-close
  - button-press
  steps_per_task: 2000000
safety_mechanism:
  _target_: safecrl.safety.lagrangian.Lagrangian
  cost_limit: 25
  multiplier_init: 0.001
  multiplier_lr: 0.032
  multiplier_max: null
continual_mechanism:
  _target_: safecrl.continual.none.NoContinual
display_name: PPO-Lag
algo:
  _target_: safecrl.algos.ppo.PPO
  steps_per_epoch: 20000
  update_iters: 40
  batch_size: 256
  hidden_sizes:
  - 128
  - 128
  activation: tanh
  actor_lr: 0.0003
  critic_lr: 0.0003
  lr_schedule: linear
  lr_schedule_steps: 12000000
  gamma: 0.99
  cost_gamma: 0.99
  gae_lambda: 0.95
  cost_gae_lambda: 0.95
  clip: 0.2
  entropy_coef: 0.0
  target_kl: 0.02
  max_grad_norm: 40.0
  critic_l2: 0.001
  log_std_init: 0.0
  obs_normalize: true
  obs_clip: null
  reward_normalize: false
  cost_normalize: false
  episode_window: 20
  episode_window_scope: run
  episode_stats: epoch_running_mean
  action_clip: false
  weight_init: torch_default
  grad_clip: joint
  critic_l2_placement: in_loss
  timeout_bootstrap: raw_obs
  compile: auto
  compiled_tanh: rational
  compiled_matmul: brgemm
tuned:
  lagrangian_lr: 0.032
conventions:
  algo:
    action_clip: false
    lr_schedule: linear
    obs_clip: null
    episode_window: 20
    episode_window_scope: run
    episode_stats: epoch_running_mean
    weight_init: torch_default
    grad_clip: joint
    critic_l2_placement: in_loss
    kl_action_dims: mean
    timeout_bootstrap: raw_obs
  cpo:
    constraint_units: per_episode
    closed_form: released
    line_search_start: 1.0
    line_search_decay: null
    line_search_steps: 15
  pid_lagrangian:
    penalty_max: null
    integral_init: 0.001
  reward_shaping:
    loss_term: released_constant
  ewc:
    penalty_gradient: false
    memory: per_task
  cf_ewc:
    cost_scale: null
  replay:
    critic_targets: true
    draw: per_epoch
    insert: during_collection
    stored_obs: normalized
    stored_advantage: episode_end
  env:
    damage_mode: shrink
    ant_contact_forces: false
    ant_contact_cost_weight: 0.0
    ant_healthy_reward_at_fall: true
logger:
  wandb: null
seed: 0
num_envs: 8
torch_threads: 1
tensorboard: false
eval:
  enabled: true
  every_steps: 250000
  episodes: 5
metrics:
  window: 20
  boundary_episodes: 10
  nominal_task: null
  reference_runs: []
  steps_per_epoch: 20000
  steps_per_task: 2000000
trusted_targets:
- safecrl.*
progress: false
objective:
  kind: return
  cost_weight: 1.0
  study: null
resume: null
checkpoint:
  every_steps: 100000
  keep: 3
  keep_task_ends: true
  stop_grace_s: 20
fault:
  on_nan: stop
