# @package _global_
# PPO+EWC: mean of the final return on the second task and on the first, revisited; Damaged HalfCheetah Velocity, proxy task, 500,000 steps per task.
#   python -m safecrl --multirun sweep=continual_ppo_ewc_halfcheetah
#   python -m safecrl.sweeps best continual_ppo_ewc_halfcheetah     # best trial -> conf/tuned/halfcheetah/ppo_ewc.yaml
defaults:
  - base/optuna_tpe
  - override /env: halfcheetah
  - override /algo: ppo_ewc

task_sequence:
  tasks: [nominal, back]
  steps_per_task: 500000

objective:
  study: continual_ppo_ewc_halfcheetah
  kind: continual

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      algo.batch_size: choice(64, 128, 256)
      algo.update_iters: int(interval(35, 45))
      tuned.ewc_lam: interval(1.0, 25.0)
