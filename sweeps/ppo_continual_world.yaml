# @package _global_
# PPO: return on the first task; Safe Continual World, proxy task, 1,000,000 steps per task.
#   python -m safecrl --multirun sweep=ppo_continual_world
#   python -m safecrl.sweeps best ppo_continual_world     # best trial -> conf/tuned/continual_world/ppo.yaml
defaults:
  - base/optuna_tpe
  - override /env: continual_world
  - override /algo: ppo

task_sequence:
  tasks: [faucet-close]
  steps_per_task: 1000000

objective:
  study: ppo_continual_world
  kind: return

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      algo.batch_size: choice(64, 128, 256)
      algo.update_iters: int(interval(35, 45))
