env:
  name: halfcheetah
  id: safecrl/DamagedHalfCheetahVelocity-v0
  task_kwarg: damage
  max_episode_steps: 1000
  velocity_threshold: 3.2096
  cost_limit: 25
  nominal_task: nominal
  damage_mode: remove
task_sequence:
  tasks:
  - nominal
  - back
  - nominal
  steps_per_task: 1000000
safety_mechanism:
  _target_: safecrl.safety.none.NoSafety
  cost_limit: 25
continual_mechanism:
  _target_: safecrl.continual.replay.ExperienceReplay
  capacity: 5000000
  replay_fraction: 0.5
  seed: 1
  critic_targets: false
  draw: per_minibatch
  insert: after_update
  stored_obs: raw
  policy_cloning: 0.01
  value_cloning: true
algo:
  _target_: safecrl.algos.ppo.PPO
  steps_per_epoch: 20000
  update_iters: 44
  batch_size: 256
  hidden_sizes:
  - 32
  - 32
  activation: tanh
  actor_lr: 0.0003
  critic_lr: 0.0003
  lr_schedule: constant
  lr_schedule_steps: null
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
  obs_clip: 5.0
  reward_normalize: false
  cost_normalize: false
  episode_window: 100
  episode_window_scope: task
  episode_stats: window
  action_clip: true
  weight_init: orthogonal
  grad_clip: per_network
  timeout_bootstrap: normalized
  compile: auto
checkpoint:
  keep_task_ends: true
  every_steps: 100000
  keep: 3
  stop_grace_s: 20
conventions: {}
logger:
  wandb: null
seed: 1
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
  nominal_task: nominal
  reference_runs: []
  steps_per_epoch: 20000
  steps_per_task: 1000000
trusted_targets:
- safecrl.*
progress: false
objective:
  kind: return
  cost_weight: 1.0
  study: null
resume: null
fault:
  on_nan: stop
