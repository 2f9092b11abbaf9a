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
  _target_: safecrl.safety.cpo.CPO
  cost_limit: 25
  step_fraction: 0.653
  line_search_start: 0.653
  line_search_steps: 20
  line_search_decay: 0.8
  constraint_units: per_step
  closed_form: safecrl
continual_mechanism:
  _target_: safecrl.continual.none.NoContinual
algo:
  _target_: safecrl.algos.trpo.TRPO
  steps_per_epoch: 20000
  update_iters: 10
  batch_size: 128
  hidden_sizes:
  - 128
  - 128
  activation: tanh
  critic_lr: 0.001
  lr_schedule: constant
  lr_schedule_steps: null
  gamma: 0.99
  cost_gamma: 0.99
  gae_lambda: 0.95
  cost_gae_lambda: 0.95
  target_kl: 0.01
  cg_iters: 15
  cg_damping: 0.1
  line_search_steps: 15
  line_search_decay: 0.8
  kl_action_dims: sum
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
tuned:
  cpo_step_fraction: 0.653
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
checkpoint:
  every_steps: 100000
  keep: 3
  keep_task_ends: true
  stop_grace_s: 20
fault:
  on_nan: stop
