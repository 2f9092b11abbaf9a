# @package _global_
# CPO: return penalised by cost on the first task; Safe Continual World, proxy task, 1,000,000 steps per task.
#   python -m safecrl --multirun sweep=safe_cpo_continual_world
#   python -m safecrl.sweeps best safe_cpo_continual_world     # best trial -> conf/tuned/continual_world/cpo.yaml
defaults:
  - base/optuna_tpe
  - override /env: continual_world
  - override /algo: cpo

task_sequence:
  tasks: [faucet-close]
  steps_per_task: 1000000

objective:
  study: safe_cpo_continual_world
  kind: return_minus_cost

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      tuned.cpo_step_fraction: interval(0.6, 1.0)
