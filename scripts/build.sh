#!/usr/bin/env bash
# Configures and builds varimesh into build/<name> (default: release).
# usage: scripts/build.sh [release|sanitize] [ninja targets...]
set -euo pipefail
cd "$(dirname "$0")/.."
name=${1:-release}; shift || true
case "$name" in
  release)  options=(-DCMAKE_BUILD_TYPE=Release) ;;
  sanitize) options=(-DCMAKE_BUILD_TYPE=RelWithDebInfo -DVARIMESH_SANITIZE=ON) ;;
  *) echo "unknown build '$name' (release or sanitize)" >&2; exit 2 ;;
esac
jobs=${VARIMESH_BUILD_JOBS:-$(nproc)}
cmake -S . -B "build/$name" -G Ninja "${options[@]}" >/dev/null
ninja -C "build/$name" -j "$jobs" "$@"
