#!/usr/bin/env bash
# Sets up a fresh machine (Debian packages), builds jwm and runs the whole test suite.
#   bash scripts/test.sh            # what .ci/run and the README run
# Env: JWM_BUILD_DIR (default build), JWM_JOBS (default: nproc)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/check-layering.sh
BUILD="${JWM_BUILD_DIR:-build}"
JOBS="${JWM_JOBS:-$(nproc)}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$BUILD" -j "$JOBS"
# Two OpenMP threads per test process and two tests at a time would oversubscribe 2 cores four-fold:
# tests are correctness checks, so run them with one thread each.
OMP_NUM_THREADS=1 ctest --test-dir "$BUILD" --output-on-failure -j "$JOBS" --timeout 600
