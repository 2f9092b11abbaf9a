#!/usr/bin/env bash
# make test-container: build the image (layers reused when nothing changed), then inside it run
# the quickstart with its results on a bind mount, the report and a video of them, and a
# read-only, non-root run that must use the compiled update step. Exits 0 with one line where
# podman cannot start containers here.
set -euo pipefail
trap 'echo "test-container: failed at line $LINENO: $BASH_COMMAND"' ERR
cd "$(dirname "$0")/.."
IMAGE=${IMAGE:-localhost/safecrl:latest}
if ! command -v podman > /dev/null || ! command -v debootstrap > /dev/null || ! podman info > /dev/null 2>&1; then
  echo "test-container: skipped: podman cannot start containers on this machine (apt-get install podman buildah runc debootstrap)"
  exit 0
fi
started=$(date +%s)
bash docker/build_image.sh
built=$(date +%s)
nofile=$(ulimit -Hn); nproc=$(ulimit -Hu)
[ "$nofile" = unlimited ] || [ "$nofile" -gt 65536 ] && nofile=65536
[ "$nproc" = unlimited ] || [ "$nproc" -gt 4096 ] && nproc=4096
RUN=(podman run --rm --runtime=runc --ulimit "nofile=$nofile:$nofile" --ulimit "nproc=$nproc:$nproc")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
chown 1000:1000 "$work"  # the image's user owns its results on the host
"${RUN[@]}" -v "$work:/work" "$IMAGE" python -m safecrl experiment=quickstart progress=false hydra.run.dir=/work/qs \
  > "$work/quickstart.log" 2>&1 || { tail -n 30 "$work/quickstart.log"; exit 1; }
test -s "$work/qs/metrics.json" && grep -q "finished: /work/qs" "$work/quickstart.log"
"${RUN[@]}" -v "$work:/work" "$IMAGE" python -m safecrl.report /work/qs --out /work/qs/report > /dev/null
test -s "$work/qs/report/index.md" && test -s "$work/qs/report/halfcheetah_curves.png"
"${RUN[@]}" -v "$work:/work" "$IMAGE" python -m safecrl.evaluate /work/qs --task back --episodes 1 \
  --video /work/qs/back.mp4 > "$work/video.log"
test -s "$work/qs/back.mp4" && grep -q "frames" "$work/video.log"
# read-only image, non-root: the compiled step loads from the image without writing next to it
"${RUN[@]}" --read-only --user 1000:1000 -v "$work:/work" "$IMAGE" python -c "
from safecrl.algos.compiled import compiled_step_kernel
assert compiled_step_kernel('auto') is not None, 'the compiled step did not load'
print('compiled step loaded read-only')" > "$work/readonly.log" 2>&1 || { cat "$work/readonly.log"; exit 1; }
"${RUN[@]}" --read-only --user 1000:1000 -v "$work:/work" "$IMAGE" python -m safecrl experiment=quickstart \
  task_sequence.steps_per_task=2000 "task_sequence.tasks=[nominal,back]" progress=false tensorboard=false \
  hydra.run.dir=/work/ro >> "$work/readonly.log" 2>&1 || { tail -n 30 "$work/readonly.log"; exit 1; }
if grep -q "compiled update step is unavailable\|building the compiled update step" "$work/readonly.log"; then
  echo "test-container: the read-only run did not use the prebuilt compiled step"; exit 1
fi
test -s "$work/ro/metrics.json"
# Slurm jobs inside the image, a multirun (cancelled, resumed) and a study: the same bytes (tests/test_cluster.py)
SAFECRL_TEST_IMAGE=$IMAGE "${PYTHON:-.venv/bin/python}" -m pytest -q -p no:cacheprovider tests/test_cluster.py \
  -k inside_the_container -rs > "$work/slurm.log" 2>&1 || { tail -n 40 "$work/slurm.log"; exit 1; }
grep -q "2 passed" "$work/slurm.log" || { echo "test-container: the Slurm test did not run:"; tail -n 5 "$work/slurm.log"; }
size=$(podman image inspect "$IMAGE" --format "{{.Size}}")
echo "test-container: passed (image $((size / 1000000)) MB; build $((built - started)) s, checks $(( $(date +%s) - built )) s)"
