#!/usr/bin/env bash
# Sets up a fresh machine, builds jwm and runs the main job end to end on this machine, fully offline:
# generate a Wall dataset, encode it with the built-in encoder into a feature cache, train the CPU-scale JEPA-WM
# (AdaLN, proprio, 2-step rollout) on 2 MPI ranks, then plan with CEM (L2, the paper's Wall budget) from the
# trained checkpoint and print the success table.
#   bash scripts/demo.sh [workdir]
# Env: JWM_DEMO_EPOCHS (default 40), JWM_DEMO_EPISODES (default 48; the paper evaluates 96), JWM_DEMO_GRID (default 2:
# the pyramid's 2x2 token grid: 16x cheaper to plan with than 8x8 at the same oracle success, docs/results.md),
# JWM_DEMO_DATA (default 192 training episodes). The best measured run (76.0 % of 96 episodes, ~40 min):
#   JWM_DEMO_DATA=768 JWM_DEMO_EPOCHS=60 JWM_DEMO_EPISODES=96 bash scripts/demo.sh runs/wall768
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
BUILD="${JWM_BUILD_DIR:-build}"
WORK="${1:-runs/demo}"
EPOCHS="${JWM_DEMO_EPOCHS:-40}"
GRID="${JWM_DEMO_GRID:-2}"
EPISODES="${JWM_DEMO_EPISODES:-48}"
DATA="${JWM_DEMO_DATA:-192}"
[[ "$DATA" =~ ^[1-9][0-9]*$ ]] || { echo "demo.sh: JWM_DEMO_DATA='$DATA': expected a positive integer" >&2; exit 2; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_WAIT_POLICY=passive
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" -j "$(nproc)"
JWM="$(pwd)/$BUILD/tools/jwm"
CONFIG="$(pwd)/configs/train/wall_cpu.yaml"
mkdir -p "$WORK"
cd "$WORK"
echo "== 1/4 generate a Wall dataset ($DATA episodes x 50 steps) on 2 MPI ranks"
[ -f wall.h5 ] || mpirun --oversubscribe -np 2 "$JWM" gen-data --env wall --episodes "$DATA" --out wall.h5 --seed 1
echo "== 2/4 encode every frame with the built-in encoder (${GRID}x$GRID tokens) into a feature cache on 2 MPI ranks"
CACHE="wall_pyramid_g$GRID.h5"
[ -f "$CACHE" ] || mpirun --oversubscribe -np 2 "$JWM" cache --data wall.h5 --out "$CACHE" --encoder pyramid --grid "$GRID"
echo "== 3/4 train the CPU-scale predictor on 2 MPI ranks ($EPOCHS epochs)"
if [ -e train/checkpoints/latest ]; then
  echo "   (run directory exists: reusing its latest checkpoint; delete $WORK/train to retrain)"
else
  mpirun --oversubscribe -np 2 "$JWM" train --config "$CONFIG" --run-dir train \
    --set data.cache="$CACHE" --set predictor.grid_h="$GRID" --set predictor.grid_w="$GRID" \
    --set optimization.epochs="$EPOCHS"
fi
echo "== 4/4 plan with CEM (L2, 300 x 30, H = 6) on $EPISODES Wall episodes on 2 MPI ranks"
mpirun --oversubscribe -np 2 "$JWM" eval --checkpoint train/checkpoints/latest --env wall --out eval \
  --set episodes="$EPISODES"
echo "== results ($WORK/eval/eval.csv)"
cat eval/eval.csv
