#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine, builds varimesh and starts the daemon on
# 127.0.0.1:8080 with its embedded defaults (data in ./varimesh-data).
# Extra arguments go to varimeshd, e.g. scripts/run-daemon.sh --workers 4
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh release varimeshd varimesh
exec build/release/server/varimeshd "$@"
