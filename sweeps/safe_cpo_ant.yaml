# @package _global_
# CPO: return penalised by cost on the first task; Damaged Ant Velocity, proxy task, 500,000 steps per task.
#   python -m safecrl --multirun sweep=safe_cpo_ant
#   python -m safecrl.sweeps best safe_cpo_ant     # best trial -> conf/tuned/ant/cpo.yaml
defaults:
  - base/optuna_tpe
  - override /env: ant
  - override /algo: cpo

task_sequence:
  tasks: [nominal]
  steps_per_task: 500000

objective:
  study: safe_cpo_ant
  kind: return_minus_cost

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      tuned.cpo_step_fraction: interval(0.6, 1.0)
