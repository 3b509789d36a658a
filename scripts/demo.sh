#!/usr/bin/env bash
# Sets up a fresh machine, builds jwm and runs the main job end to end on this machine, fully offline:
# generate a Wall dataset, encode it with the built-in encoder into a feature cache, train the CPU-scale JEPA-WM
# (AdaLN, proprio, 2-step rollout) on 2 MPI ranks, then plan with CEM (L2, the paper's Wall budget) from the
# trained checkpoint and print the success table.
#   bash scripts/demo.sh [workdir]
# Env: JWM_DEMO_EPOCHS (default 2), JWM_DEMO_EPISODES (default 8; the paper evaluates 96)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
BUILD="${JWM_BUILD_DIR:-build}"
WORK="${1:-runs/demo}"
EPOCHS="${JWM_DEMO_EPOCHS:-2}"
EPISODES="${JWM_DEMO_EPISODES:-8}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_WAIT_POLICY=passive
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" -j "$(nproc)"
JWM="$(pwd)/$BUILD/tools/jwm"
CONFIG="$(pwd)/configs/train/wall_cpu.yaml"
mkdir -p "$WORK"
cd "$WORK"
echo "== 1/4 generate a Wall dataset (192 episodes x 50 steps) on 2 MPI ranks"
[ -f wall.h5 ] || mpirun --oversubscribe -np 2 "$JWM" gen-data --env wall --episodes 192 --out wall.h5 --seed 1
echo "== 2/4 encode every frame with the built-in encoder into a feature cache on 2 MPI ranks"
[ -f wall_pyramid.h5 ] || mpirun --oversubscribe -np 2 "$JWM" cache --data wall.h5 --out wall_pyramid.h5 --encoder pyramid
echo "== 3/4 train the CPU-scale predictor on 2 MPI ranks ($EPOCHS epochs)"
if [ -e train/checkpoints/latest ]; then
  echo "   (run directory exists: reusing its latest checkpoint; delete $WORK/train to retrain)"
else
  mpirun --oversubscribe -np 2 "$JWM" train --config "$CONFIG" --run-dir train \
    --set data.cache=wall_pyramid.h5 --set optimization.epochs="$EPOCHS"
fi
echo "== 4/4 plan with CEM (L2, 300 x 30, H = 6) on $EPISODES Wall episodes on 2 MPI ranks"
mpirun --oversubscribe -np 2 "$JWM" eval --checkpoint train/checkpoints/latest --env wall --out eval \
  --set episodes="$EPISODES"
echo "== results ($WORK/eval/eval.csv)"
cat eval/eval.csv
