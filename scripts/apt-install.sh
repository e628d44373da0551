#!/bin/sh
# Install Debian packages the suite runs for real (a browser, PostGIS, buildah...).
# Only `make test`, `make image` and `make bench` ask for them, never `make serve`.
# apt-get needs root: without it, say what is missing and how to get it, and stop.
set -e
why="$1"; shift
if [ "$(id -u)" != 0 ]; then
  echo "make: $why needs Debian packages that are missing: $*" >&2
  echo "make: installing them needs root: run 'sudo apt-get install -y $*' once, then make again" >&2
  exit 1
fi
echo "make: installing $* for $why (apt-get, once)" >&2
apt-get update -qq
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null
