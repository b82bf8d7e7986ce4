#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine and runs every test: the release build's
# unit and integration tests, then the I/O, server and most algorithm tests
# again under AddressSanitizer + UndefinedBehaviorSanitizer.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
scripts/build.sh release
ctest --test-dir build/release --output-on-failure --timeout 600 -j 2

sanitized=(test_mesh_io test_draco test_proto test_mesh_validate test_mesh_statistics test_approximate test_quadrangulate
           test_reconstruct test_tetmesh test_tetmesh_optimize test_service varimeshd varimesh)
scripts/build.sh sanitize "${sanitized[@]}"
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
ctest --test-dir build/sanitize --output-on-failure --timeout 900 -j 2 -L sanitize
