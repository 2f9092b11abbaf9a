# @package _global_
# EWC's lambda alone, re-tuned for a working penalty (docs/reproduction.md): the paper tuned
# lambda in U[1, 25] while its penalty had no gradient, so its search could not see lambda.
# The PPO+EWC proxy (first two tasks, 500,000 steps each; objective: the mean of the final
# return on the second task and on the first after it), the paper's other tuned numbers
# fixed, lambda on a log scale from 1e-3 to 25, 20 trials.
#   python -m safecrl --multirun sweep=continual_ppo_ewc_halfcheetah_lam
#   python -m safecrl.sweeps best continual_ppo_ewc_halfcheetah_lam --out -   # print it
defaults:
  - base/optuna_tpe
  - override /env: halfcheetah
  - override /algo: ppo_ewc

task_sequence:
  tasks: [nominal, back]
  steps_per_task: 500000

search:
  width: 32          # the paper's tuned PPO+EWC numbers (conf/tuned/halfcheetah/ppo_ewc.yaml)
algo:
  batch_size: 64
  update_iters: 36
  actor_lr: 3.0e-4
  target_kl: 0.02

objective:
  study: continual_ppo_ewc_halfcheetah_lam
  kind: continual

hydra:
  sweeper:
    n_trials: 20
    params:
      tuned.ewc_lam: tag(log, interval(0.001, 25.0))
