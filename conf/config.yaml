# Primary config of `python -m safecrl`. Every group below is a folder of conf/;
# pick an option with `group=option`, change a value with `group.key=value`.
defaults:
  - env: halfcheetah
  - task_sequence: ${env}          # each env brings the paper's default sequence
  - safety_mechanism: none
  - continual_mechanism: none
  - algo: ppo                      # a preset: base learner + mechanisms + numbers
  - optional tuned: ${env}/${algo}  # the paper's tuned numbers for this env x algo, if any
  - conventions: safecrl            # conventions=paper_code: what the paper's released code did
  - logger: tensorboard             # logger=wandb adds Weights & Biases
  - _self_
  - experiment: null               # optional preset over everything, e.g. experiment=quickstart
  - optional sweep: null           # a hyperparameter search (files in sweeps/): --multirun sweep=NAME

seed: 0
num_envs: 8            # parallel copies of the env stepped in-process (docs/design.md: Vectorisation)
torch_threads: 1       # small MLPs: one thread per run is fastest; use the other core for a 2nd seed
tensorboard: true
eval:                  # every task of the sequence, periodically, without learning -> eval.csv
  enabled: true
  every_steps: 100000  # one evaluation: 0.9 s HalfCheetah, 3-5 s Ant: ~2% and ~7% of training
  episodes: 5          # per task, run in parallel env copies, deterministic actions
metrics:               # metrics.json at the end of a run (safecrl/metrics.py)
  window: 20           # episodes averaged at the start/end of a visit
  boundary_episodes: 10  # K: episodes before/after a task switch for the boundary cost spike
  nominal_task: ${oc.select:env.nominal_task,null}  # switches into it are repairs (null: just switches)
  reference_runs: []   # single-task runs (with eval.csv) for forward transfer
  steps_per_epoch: ${algo.steps_per_epoch}          # the epoch layout, for the paper-unit metrics
  steps_per_task: ${task_sequence.steps_per_task}
trusted_targets: ["safecrl.*"]  # packages whose classes a config may name in _target_
progress: true         # live progress display when attached to a terminal
objective:             # what a run returns to a sweeper, from its last evaluation (safecrl/sweeps.py)
  kind: return         # return | return_minus_cost | continual (mean over the sequence's first two tasks)
  cost_weight: 1.0     # return_minus_cost: return - cost_weight * cost (per evaluation episode)
  study: null          # set by a sweep: its study's name
resume: null           # RUN_DIR: continue that run from its newest checkpoint, with its own config
checkpoint:            # RUN_DIR/checkpoints/step_*.pt, written atomically
  every_steps: 100000  # and at every task end
  keep: 3              # the newest few are kept
  keep_task_ends: true # and the one at every task end besides them (the policy per task end: 1-3 MB each)
  stop_grace_s: 20     # SIGTERM/Ctrl-C: checkpoint at the end of the epoch if it ends within this
fault:
  on_nan: stop         # a NaN/inf in data, a loss or a gradient: stop (exit non-zero) | skip (count, go on)

hydra:
  help:  # python -m safecrl --help (the groups a user picks; internal ones such as tuned/* are left out)
    app_name: safecrl
    template: |-
      safecrl: safe continual reinforcement learning (benchmarks, methods and metrics of Coursey et
      al., "Safe Continual Reinforcement Learning in Non-stationary Environments").

      python -m safecrl [group=option ...] [key=value ...]     train through a task sequence
      python -m safecrl --multirun key=a,b ...                  several runs (or a sweep=...)

      Examples:
        python -m safecrl                                       PPO, Damaged HalfCheetah, the paper's 8 tasks
        python -m safecrl experiment=quickstart                 the same cycle with tiny budgets (a minute)
        python -m safecrl algo=cf_ewc env=ant seed=1
        python -m safecrl algo=cpo conventions=paper_code       what the paper's released code ran
        python -m safecrl --multirun hydra/launcher=joblib hydra.launcher.n_jobs=2 seed=0,1
        python -m safecrl resume=RUN_DIR                        continue an interrupted run exactly
        python -m safecrl --cfg job                             print the composed config

      Groups (group=option; algo's options are presets: a base and its mechanisms):
        env                  ${safecrl.options:env}
        algo                 ${safecrl.options:algo}
        safety_mechanism     ${safecrl.options:safety_mechanism}
        continual_mechanism  ${safecrl.options:continual_mechanism}
        conventions          ${safecrl.options:conventions}
        experiment           ${safecrl.options:experiment}
        logger               ${safecrl.options:logger}
        sweep                a file of sweeps/ (with --multirun), e.g. ppo_halfcheetah
        hydra/launcher       joblib, slurm, submitit_local (with --multirun)

      Other commands:
        python -m safecrl.report DIRS --out DIR                tables and figures of many runs
        python -m study report DIRS --out DIR                  the same, the paper's numbers beside (a checkout)
        python -m safecrl.metrics RUN_DIR                      recompute a run's metrics.json
        python -m safecrl.evaluate RUN_DIR [--video out.mp4]   evaluate and film a trained policy
        python -m study run NAME                               a checkout's paper study (study/): many runs
        python -m safecrl.sweeps best NAME                     a sweep's best trial as tuned numbers
        python -m safecrl.bench                                throughput against Stable-Baselines3

      Every key with its current value: python -m safecrl --cfg job. README.md and docs/ say more.
  run:
    dir: ${safecrl.or:${resume},outputs/${env.name}/${hydra:runtime.choices.algo}/${now:%Y-%m-%d_%H-%M-%S}_seed${seed}}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra:runtime.choices.algo}_seed${seed}
  job:
    chdir: false
