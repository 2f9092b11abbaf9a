# @package hydra.launcher
# Slurm through submitit: `python -m safecrl --multirun hydra/launcher=slurm seed=0,1,2,3,4`.
# Each job is one run (one process, one torch thread, its envs in-process); resources below are
# for one run and can be overridden per sweep (hydra.launcher.partition=gpu ...). docs/clusters.md
# says what happens on cancel, time-out and pre-emption, and how to resume a whole matrix.
defaults:
  - safecrl_slurm_schema   # submitit_slurm's options plus python (safecrl/cluster.py)

# safecrl's launcher: job states from squeue where sacct has no accounting (else a cancelled job
# is never seen to end), and a job that ends without a result fails alone (safecrl/cluster.py)
_target_: safecrl.cluster.SlurmLauncher
partition: null          # your cluster's partition (null: Slurm's default)
timeout_min: 240         # wall-clock limit per job (8M HalfCheetah steps: ~35 min on one core)
cpus_per_task: 2
mem_gb: 8                # replay with its 5M buffer on Ant: ~3 GB; Continual World runs: ~2 GB
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
name: safecrl_${hydra:runtime.choices.algo}   # the job name squeue shows
array_parallelism: 64    # jobs of one sweep running at once
max_num_timeout: 3       # requeues after pre-emption or time-out (each resumes where it stopped)
signal_delay_s: 120      # SIGUSR2 this long before the time limit: checkpoint, then requeue
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # the jobs' logs: <job id>_0_log.out / .err
setup: []                # shell lines run before each job, e.g. ["module load apptainer"]
# the command that starts Python in each job: null, this interpreter; inside the image, e.g.
# "apptainer exec --bind $PWD safecrl.sif python" (docs/clusters.md, "Jobs inside the container")
python: null
