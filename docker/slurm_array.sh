#!/bin/bash
# One safecrl run per Slurm array task, inside the container image (Apptainer/Singularity).
#   sbatch --array=0-4 docker/slurm_array.sh algo=cf_ewc env=ant      # seeds 0-4
# Each task has its own fixed run directory, so a requeued task resumes where it stopped.
#SBATCH --job-name=safecrl
#SBATCH --cpus-per-task=2
#SBATCH --mem=8G
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
IMAGE=${SAFECRL_IMAGE:-safecrl.sif}
SEED=${SLURM_ARRAY_TASK_ID:-0}
NAME=$(echo "$*" | tr -c 'A-Za-z0-9._-' '_')  # a safe folder name from the overrides
RUN_DIR=outputs/slurm/${NAME:-default}/seed${SEED}
mkdir -p outputs
if [ -d "$RUN_DIR/run_config" ]; then   # requeued: continue the run
  exec apptainer exec --bind "$PWD/outputs:/app/outputs" "$IMAGE" \
    python -m safecrl resume="/app/$RUN_DIR" progress=false
fi
exec apptainer exec --bind "$PWD/outputs:/app/outputs" "$IMAGE" \
  python -m safecrl "$@" seed="$SEED" hydra.run.dir="/app/$RUN_DIR" progress=false
