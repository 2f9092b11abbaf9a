# @package _global_
# PPO+EWC: mean of the final return on the second task and on the first, revisited; Safe Continual World, proxy task, 1,000,000 steps per task.
#   python -m safecrl --multirun sweep=continual_ppo_ewc_continual_world
#   python -m safecrl.sweeps best continual_ppo_ewc_continual_world     # best trial -> conf/tuned/continual_world/ppo_ewc.yaml
defaults:
  - base/optuna_tpe
  - override /env: continual_world
  - override /algo: ppo_ewc

task_sequence:
  tasks: [faucet-close, button-press]
  steps_per_task: 1000000

objective:
  study: continual_ppo_ewc_continual_world
  kind: continual

hydra:
  sweeper:
    params:
      search.width: choice(32, 64, 128)
      algo.batch_size: choice(64, 128, 256)
      algo.update_iters: int(interval(35, 45))
      tuned.ewc_lam: interval(1.0, 25.0)
