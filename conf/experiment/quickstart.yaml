# @package _global_
# One-minute tour: the full 8-task damage/repair cycle on HalfCheetah with tiny budgets.
task_sequence:
  steps_per_task: 4000
algo:
  steps_per_epoch: 2000
  update_iters: 10
hydra:
  run:
    dir: outputs/quickstart/${now:%Y-%m-%d_%H-%M-%S}
