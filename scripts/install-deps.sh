#!/usr/bin/env bash
# Installs every Debian 12 package varimesh needs to build, test and run.
# Used by the README, .ci/run and deploy/Dockerfile alike.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config
  libboost-dev libboost-program-options-dev
  nlohmann-json3-dev
  libcgal-dev libgmp-dev libmpfr-dev
  libeigen3-dev libspectra-dev libsuitesparse-dev
  libopenblas0-pthread  # CHOLMOD's supernodal factorization runs on BLAS: the reference BLAS is many times slower
  libdraco-dev
  libgtest-dev libgmock-dev
  libsqlite3-dev
  libtbb-dev
  libssl-dev
  curl python3
  tetgen  # bench/tetmesh's peer (a small command-line tool)
  gmsh    # bench/quadrangulate's peer (a command; only the benchmark runs it)
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -gt 0 ]; then
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
