#!/usr/bin/env bash
# Build the image daemonless with buildah: docker/build.sh [TAG] [CONTEXT]
#
# RUN steps see this machine's CA bundle and pip's and npm's system-wide
# configuration (registry mirrors, certificates) through read-only mounts,
# each where it exists; none of it is baked into the image.  Layers are
# cached, so a rebuild with the same lock files reuses the installs.
set -euo pipefail
tag=${1:-localhost/ston-service:latest}
ctx=${2:-.}
mounts=()
for f in /etc/ssl/certs/ca-certificates.crt /etc/pip.conf /etc/xdg/pip /etc/npmrc /usr/etc/npmrc; do
  if [ -e "$f" ]; then mounts+=(-v "$f:$f:ro"); fi
done
exec buildah bud --isolation chroot --pull=never --format docker --layers "${mounts[@]}" \
  -f "$ctx/docker/Dockerfile" -t "$tag" "$ctx"
