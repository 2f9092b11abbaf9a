#!/usr/bin/env bash
# Python inside the image, for a Slurm job started by podman (hydra.launcher.python):
#   hydra.launcher.python="'bash docker/podman_python.sh IMAGE MOUNT...'"
# podman's container is kept by conmon, outside the job's process tree: a cancelled job would
# kill this client and leave the container training on. So the signals Slurm sends (SIGTERM on
# scancel, SIGUSR2 before a time limit) are passed to the container itself, whose run then
# checkpoints and exits, and this script waits for it. Slurm's and submitit's variables go in.
set -uo pipefail
image=$1; shift
mounts=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do mounts+=(-v "$1:$1"); shift; done
[ "${1:-}" = -- ] && shift
cid=$(mktemp -u "${TMPDIR:-/tmp}/safecrl-podman.XXXXXX")
podman run --rm --runtime=runc --ulimit nofile=4096:4096 --ulimit nproc=4096:4096 --user 0:0 \
  --cidfile "$cid" --env 'SLURM_*' --env 'SUBMITIT_*' "${mounts[@]}" -w "$PWD" "$image" python "$@" &
client=$!
forward() { [ -s "$cid" ] && podman kill --signal "$1" "$(cat "$cid")" > /dev/null 2>&1; }
trap 'forward TERM' TERM
trap 'forward USR2' USR2
status=0
while kill -0 "$client" 2> /dev/null; do wait "$client"; status=$?; done
rm -f "$cid"
exit "$status"
