#!/usr/bin/env bash
# Python inside the image, for a Slurm job started by podman (hydra.launcher.python):
#   hydra.launcher.python="'bash docker/podman_python.sh IMAGE MOUNT...'"
# podman's container is kept by conmon, outside the job's process tree: a cancelled job would
# kill this client and leave the container training on. So the signals Slurm sends (SIGTERM on
# scancel, SIGUSR2 before a time limit) are passed to the container itself, whose run then
# checkpoints and exits, and this script waits for it. Slurm's and submitit's variables go in.
# Each kind of signal reaches the container once and at once: Slurm signals every process of the
# job, this script often twice (through srun and slurmstepd), and a run takes a second SIGTERM
# as "stop now", before its epoch's checkpoint. So the client proxies nothing (--sig-proxy=false;
# it then exits on the signal, and the container's output goes on in its run's log only) and
# this script kills the container's process itself, without `podman kill`'s start-up time, which
# under load can outlast Slurm's KillWait.
set -uo pipefail
image=$1; shift
mounts=()
while [ $# -gt 0 ] && [ "$1" != -- ]; do mounts+=(-v "$1:$1"); shift; done
[ "${1:-}" = -- ] && shift
cid=$(mktemp -u "${TMPDIR:-/tmp}/safecrl-podman.XXXXXX")
podman run --rm --sig-proxy=false --runtime=runc --ulimit nofile=4096:4096 --ulimit nproc=4096:4096 \
  --user 0:0 --cidfile "$cid" --env 'SLURM_*' --env 'SUBMITIT_*' "${mounts[@]}" -w "$PWD" "$image" \
  python "$@" &
client=$!
pid=0  # the container's first process as the host sees it, once it runs
find_pid() {
  [ "$pid" != 0 ] || [ ! -s "$cid" ] && return
  pid=$(podman inspect --format '{{.State.Pid}}' "$(cat "$cid")" 2> /dev/null) || pid=0
  [ -n "$pid" ] || pid=0
}
forwarded=" " pending=""
forward() {  # each kind once; one that comes before the container runs is sent when it does
  case $forwarded in *" $1 "*) return ;; esac
  find_pid
  if [ "$pid" != 0 ]; then kill -s "$1" "$pid" 2> /dev/null; forwarded+="$1 "
  else pending+=" $1"; fi
}
trap 'forward TERM' TERM
trap 'forward USR2' USR2
# waits for a background process, answering signals meanwhile (a foreground one would hold them)
await() { while kill -0 "$1" 2> /dev/null; do wait "$1"; done; wait "$1"; }
while [ "$pid" = 0 ] && kill -0 "$client" 2> /dev/null; do find_pid; [ "$pid" != 0 ] || sleep 0.5; done
for signal in $pending; do forward "$signal"; done
await "$client"; status=$?
# a client without sig-proxy exits on SIGTERM or SIGUSR2 at once: wait for the container itself,
# whose status is the job's
if [ -s "$cid" ] && podman container exists "$(cat "$cid")" 2> /dev/null; then
  podman wait "$(cat "$cid")" > "$cid.status" 2> /dev/null &
  await $! && [ -s "$cid.status" ] && status=$(cat "$cid.status")
fi
rm -f "$cid" "$cid.status"
exit "$status"
