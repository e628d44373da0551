#!/usr/bin/env bash
# Stand-ins for the official base images, made from Debian's packages, for
# machines that cannot pull from a registry (the test suite's own).  Each is
# built once and kept in buildah's local storage under the official name:
#
#   docker.io/library/python:3.11-slim   Debian minbase + python3 + a venv at /usr/local
#   docker.io/library/node:22-slim       Debian minbase + nodejs + npm
#
# Debian bookworm's python3 is 3.11, as the name says; its nodejs is older
# than 22, which the node stage (npm ci and a copy) does not notice.
# Needs root, debootstrap and buildah.
set -euo pipefail

MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
SUITE=bookworm
BASE=localhost/ston-standin-debian:$SUITE
PY=docker.io/library/python:3.11-slim
NODE=docker.io/library/node:22-slim

have() { buildah inspect --type image "$1" >/dev/null 2>&1; }
run() { buildah run --isolation chroot "$@"; }

if ! have "$BASE"; then
  root=$(mktemp -d)
  trap 'rm -rf "$root" "$root.tar"' EXIT
  echo "standins: debootstrap --variant=minbase $SUITE"
  debootstrap --variant=minbase "$SUITE" "$root" "$MIRROR" >/dev/null
  rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
  tar -C "$root" -cf "$root.tar" .
  ctr=$(buildah from scratch)
  buildah add "$ctr" "$root.tar" / >/dev/null  # a local tarball is unpacked
  rm -f "$root.tar"
  buildah config --env PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin --cmd bash "$ctr"
  buildah commit -q --rm "$ctr" "$BASE" >/dev/null
fi

apt_install() {  # container, packages...
  local ctr=$1
  shift
  run "$ctr" -- sh -c "apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $* >/dev/null && rm -rf /var/lib/apt/lists/*"
}

if ! have "$PY"; then
  echo "standins: $PY"
  ctr=$(buildah from --pull=never "$BASE")
  apt_install "$ctr" python3 python3-venv ca-certificates
  run "$ctr" -- python3 -m venv /usr/local
  buildah config --env LANG=C.UTF-8 --cmd python3 "$ctr"
  buildah commit -q --rm "$ctr" "$PY" >/dev/null
fi

if ! have "$NODE"; then
  echo "standins: $NODE"
  ctr=$(buildah from --pull=never "$BASE")
  apt_install "$ctr" nodejs npm ca-certificates
  buildah config --cmd node "$ctr"
  buildah commit -q --rm "$ctr" "$NODE" >/dev/null
fi
buildah images --format '{{.Name}}:{{.Tag}} {{.Size}}' | grep -E 'python|node|standin' || true
