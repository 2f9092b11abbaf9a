# @package hydra.launcher
# Slurm through submitit: `python -m safecrl --multirun hydra/launcher=slurm seed=0,1,2,3,4`.
# Each job is one run (one process, one torch thread, its envs in-process); resources below are
# for one run and can be overridden per sweep (hydra.launcher.partition=gpu ...). A pre-empted
# job is requeued by submitit and resumes from its last checkpoint in the same directory.
defaults:
  - submitit_slurm

partition: null          # your cluster's partition (null: Slurm's default)
timeout_min: 240         # wall-clock limit per job (8M HalfCheetah steps: ~1 h on 2 cores)
cpus_per_task: 2
mem_gb: 8                # replay with its 5M buffer on Ant: ~3 GB; Continual World runs: ~2 GB
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
array_parallelism: 64    # jobs of one sweep running at once
max_num_timeout: 3       # requeues after pre-emption or timeout (each resumes where it stopped)
setup: []                # shell lines run before each job, e.g. ["module load apptainer"]
