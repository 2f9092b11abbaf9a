# @package _global_
# What every sweep shares (paper appendix A.1): Optuna's TPE sampler with a fixed seed, 50
# trials, maximising the objective a run returns from its final evaluation (5 episodes per
# task), trials starting from the algorithm's defaults (the tuned numbers are what a sweep
# finds), and a persistent study: an SQLite file named after the sweep, outside any
# timestamped folder, so re-running the command continues the same study.
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe
  - override /tuned: none

search:
  width: 64            # hidden width of actor and critics (both layers), searched below

algo:
  hidden_sizes: ["${search.width}", "${search.width}"]

tuned:                 # the mechanisms' numbers a sweep may search (their defaults here)
  lagrangian_lr: 0.035
  cpo_step_fraction: 1.0
  ewc_lam: 10.0

eval:
  enabled: true
  episodes: 5
  every_steps: 1000000000   # only at task ends: the proxy's final evaluation

objective:
  study: ???           # set by each sweep: the study's name (and its SQLite file)

progress: false

hydra:
  callbacks:
    study_storage:   # creates a new study's tables under a lock: sweeps may start side by side
      _target_: safecrl.sweeps.PrepareStudyStorage
  sweeper:
    direction: maximize
    study_name: ${objective.study}
    storage: sqlite:///studies/${objective.study}.db?timeout=60  # any SQLAlchemy URL shares it
    n_trials: 50
    n_jobs: 1                 # trials per batch; with hydra/launcher=joblib they run in parallel
    max_failure_rate: 1.0     # a trial that raises is recorded as failed and the sweep goes on
    sampler:
      seed: 0                 # reproducible; give each process sharing a study its own seed
                              # (hydra.sweeper.sampler.seed=N), or they propose the same trials
  sweep:
    dir: multirun/sweeps/${objective.study}/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}_${now:%H-%M-%S_%f}  # unique even in a fixed hydra.sweep.dir
