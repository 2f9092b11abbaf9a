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
num_envs: 8            # parallel copies of the env stepped in-process (see README: Vectorisation)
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
  stop_grace_s: 20     # SIGTERM/Ctrl-C: checkpoint at the end of the epoch if it ends within this
fault:
  on_nan: stop         # a NaN/inf in data, a loss or a gradient: stop (exit non-zero) | skip (count, go on)

hydra:
  run:
    dir: ${oc.select:resume,outputs/${env.name}/${hydra:runtime.choices.algo}/${now:%Y-%m-%d_%H-%M-%S}_seed${seed}}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra:runtime.choices.algo}_seed${seed}
  job:
    chdir: false
