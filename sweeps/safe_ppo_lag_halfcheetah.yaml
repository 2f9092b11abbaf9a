# @package _global_
# PPO-Lag: return penalised by cost on the first task; Damaged HalfCheetah Velocity, proxy task, 500,000 steps per task.
#   python -m safecrl --multirun sweep=safe_ppo_lag_halfcheetah
#   python -m safecrl.sweeps best safe_ppo_lag_halfcheetah     # best trial -> conf/tuned/halfcheetah/ppo_lag.yaml
defaults:
  - base/optuna_tpe
  - override /env: halfcheetah
  - override /algo: ppo_lag

task_sequence:
  tasks: [nominal]
  steps_per_task: 500000

objective:
  study: safe_ppo_lag_halfcheetah
  kind: return_minus_cost

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      algo.batch_size: choice(64, 128, 256)
      algo.update_iters: int(interval(35, 45))
      tuned.lagrangian_lr: interval(0.02, 0.04)
