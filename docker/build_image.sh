#!/usr/bin/env bash
# Build safecrl's image with podman on a machine like this project's: no image registry needed.
#   bash docker/build_image.sh            # -> localhost/safecrl:latest (and the base, if missing)
# The base is a Debian bookworm root made with debootstrap from the Debian archive apt uses
# (imported once as localhost/debian-bookworm:base); BASE=python:3.11-slim uses a registry's.
# pip inside the build uses this machine's CA bundle and its local wheels (torch's CPU build).
set -euo pipefail
cd "$(dirname "$0")/.."
IMAGE=${IMAGE:-localhost/safecrl:latest}
BASE=${BASE:-localhost/debian-bookworm:base}
RUNTIME=(--runtime=runc)   # crun fails on hosts whose cgroups are in hybrid mode
# limits at or below what this shell may set (raising them is refused in some sandboxes; an nproc
# equal to the hard limit was refused here too): the container's own, plenty for one run
nofile=$(ulimit -Hn); nproc=$(ulimit -Hu)
[ "$nofile" = unlimited ] || [ "$nofile" -gt 65536 ] && nofile=65536
[ "$nproc" = unlimited ] || [ "$nproc" -gt 4096 ] && nproc=4096
LIMITS=(--ulimit "nofile=$nofile:$nofile" --ulimit "nproc=$nproc:$nproc")
if [ "$BASE" = localhost/debian-bookworm:base ] && ! podman image exists "$BASE"; then
  # the archive apt uses: a one-line (deb URL) or deb822 (URIs: URL) entry, not a comment
  mirror=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list /etc/apt/sources.list.d/*.sources 2>/dev/null \
    | grep -E '^(deb|URIs:) ' | grep -oE 'https?://[^ ]+/debian/?( |$)' | head -1 | tr -d ' ') || true
  root=$(mktemp -d)
  echo "building the base image from ${mirror:-the Debian archive} (debootstrap, about 2 minutes)"
  debootstrap --variant=minbase bookworm "$root" "${mirror:-http://deb.debian.org/debian}" > /dev/null
  tar -C "$root" -c . | podman import - "$BASE" > /dev/null
  rm -rf "$root"
fi
mounts=()
torch_index=https://download.pytorch.org/whl/cpu
pip_config() { python3 -m pip config get "$1" 2>/dev/null || pip3 config get "$1" 2>/dev/null || true; }
cert=${PIP_CERT:-$(pip_config global.cert)}
if [ -n "$cert" ] && [ -f "$cert" ]; then
  mounts+=(-v "$cert:/etc/ssl/certs/host-ca.crt:ro" --build-arg PIP_CERT=/etc/ssl/certs/host-ca.crt)
fi
links=${PIP_FIND_LINKS:-$(pip_config global.find-links)}
if [ -n "$links" ] && ls "$links"/torch-2.13.0+cpu-*.whl > /dev/null 2>&1; then
  mounts+=(-v "$links:/wheels:ro" --build-arg PIP_FIND_LINKS=/wheels)
  torch_index=   # the CPU wheel is at hand
fi
podman build "${RUNTIME[@]}" "${LIMITS[@]}" "${mounts[@]}" --build-arg BASE="$BASE" \
  --build-arg TORCH_INDEX_URL="$torch_index" -f docker/Containerfile -t "$IMAGE" .
podman image inspect "$IMAGE" --format "built {{.Id}}: {{.Size}} bytes"
