# @package _global_
# PPO-Lag: return penalised by cost on the first task; Safe Continual World, proxy task, 1,000,000 steps per task.
#   python -m safecrl --multirun sweep=safe_ppo_lag_continual_world
#   python -m safecrl.sweeps best safe_ppo_lag_continual_world     # best trial -> conf/tuned/continual_world/ppo_lag.yaml
defaults:
  - base/optuna_tpe
  - override /env: continual_world
  - override /algo: ppo_lag

task_sequence:
  tasks: [faucet-close]
  steps_per_task: 1000000

objective:
  study: safe_ppo_lag_continual_world
  kind: return_minus_cost

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      algo.batch_size: choice(64, 128, 256)
      algo.update_iters: int(interval(35, 45))
      tuned.lagrangian_lr: interval(0.02, 0.04)
