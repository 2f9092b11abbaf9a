# @package _global_
# PPO: return on the first task; Damaged Ant Velocity, proxy task, 500,000 steps per task.
#   python -m safecrl --multirun sweep=ppo_ant
#   python -m safecrl.sweeps best ppo_ant     # best trial -> conf/tuned/ant/ppo.yaml
defaults:
  - base/optuna_tpe
  - override /env: ant
  - override /algo: ppo

task_sequence:
  tasks: [nominal]
  steps_per_task: 500000

objective:
  study: ppo_ant
  kind: return

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      algo.batch_size: choice(64, 128, 256)
      algo.update_iters: int(interval(35, 45))
