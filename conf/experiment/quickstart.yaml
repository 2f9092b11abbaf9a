# @package _global_
# One-minute tour: the full 8-task damage/repair cycle on HalfCheetah with tiny budgets.
num_envs: 2              # 4,000 steps per env per task: 4 whole episodes each
task_sequence:
  steps_per_task: 8000
algo:
  steps_per_epoch: 2000
  update_iters: 10
hydra:
  run:
    dir: outputs/quickstart/${hydra:runtime.choices.algo}/${now:%Y-%m-%d_%H-%M-%S}
metrics:                 # 8 finished episodes per task visit: windows to match
  window: 8
  boundary_episodes: 4
