# @package _global_
# CPPO-PID: return penalised by cost on the first task; Damaged Ant Velocity, proxy task, 500,000 steps per task.
#   python -m safecrl --multirun sweep=safe_cppo_pid_ant
#   python -m safecrl.sweeps best safe_cppo_pid_ant     # best trial -> conf/tuned/ant/cppo_pid.yaml
defaults:
  - base/optuna_tpe
  - override /env: ant
  - override /algo: cppo_pid

task_sequence:
  tasks: [nominal]
  steps_per_task: 500000

objective:
  study: safe_cppo_pid_ant
  kind: return_minus_cost

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      algo.batch_size: choice(64, 128, 256)
      algo.update_iters: int(interval(35, 45))
