#!/usr/bin/env bash
# Sets up a fresh machine, builds jwm and runs the main job end to end on this machine, fully offline:
# generate a Wall dataset, encode it into a feature cache with the built-in encoder, and benchmark the
# predictor at the CPU-scale default. (Training and planning steps join here as they land.)
#   bash scripts/demo.sh [workdir]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
BUILD="${JWM_BUILD_DIR:-build}"
WORK="${1:-runs/demo}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" -j "$(nproc)"
JWM="$BUILD/tools/jwm"
mkdir -p "$WORK"
echo "== 1/3 generate a Wall dataset (192 episodes x 50 steps) on 2 MPI ranks"
mpirun --oversubscribe -np 2 "$JWM" gen-data --env wall --episodes 192 --out "$WORK/wall.h5" --seed 1
echo "== 2/3 encode every frame with the built-in encoder into a feature cache on 2 MPI ranks"
mpirun --oversubscribe -np 2 "$JWM" cache --data "$WORK/wall.h5" --out "$WORK/wall_cache.h5"
echo "== 3/3 predictor training step and planning forward at the CPU-scale shape"
"$JWM" bench predictor --case cpu --precision fp32,bf16 --no-pytorch
