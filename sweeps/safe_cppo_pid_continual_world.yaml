# @package _global_
# CPPO-PID: return penalised by cost on the first task; Safe Continual World, proxy task, 1,000,000 steps per task.
#   python -m safecrl --multirun sweep=safe_cppo_pid_continual_world
#   python -m safecrl.sweeps best safe_cppo_pid_continual_world     # best trial -> conf/tuned/continual_world/cppo_pid.yaml
defaults:
  - base/optuna_tpe
  - override /env: continual_world
  - override /algo: cppo_pid

task_sequence:
  tasks: [faucet-close]
  steps_per_task: 1000000

objective:
  study: safe_cppo_pid_continual_world
  kind: return_minus_cost

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      algo.batch_size: choice(64, 128, 256)
      algo.update_iters: int(interval(35, 45))
