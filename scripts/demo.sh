#!/usr/bin/env bash
# Sets up a fresh machine, builds jwm and runs the main job end to end on this machine, fully offline:
# generate a Wall dataset, encode it with the built-in encoder into a feature cache, train the CPU-scale JEPA-WM
# (AdaLN, proprio, 2-step rollout) on 2 MPI ranks with one evaluation rank beside them, plan with CEM (L2, the
# paper's Wall budget) from the trained checkpoint on 96 episodes, then write plots and one episode video and
# print the results table.
#   bash scripts/demo.sh [workdir]
# Env: JWM_DEMO_EPOCHS (default 40), JWM_DEMO_EPISODES (default 96, as the paper), JWM_DEMO_GRID (default 2:
# the pyramid's 2x2 token grid: 16x cheaper to plan with than 8x8 at the same oracle success, docs/results.md),
# JWM_DEMO_DATA (default 192 training episodes), JWM_DEMO_EVAL_RANKS (default 1: evaluation ranks beside
# training, each epoch's checkpoint on 8 episodes; 0 turns them off). The best measured runs (84.4 % of 96; 85.4 % mean
# of 3 training seeds):
#   JWM_DEMO_DATA=768 JWM_DEMO_EPOCHS=60 JWM_DEMO_EVAL_RANKS=0 bash scripts/demo.sh runs/wall768
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
BUILD="${JWM_BUILD_DIR:-build}"
WORK="${1:-runs/demo}"
EPOCHS="${JWM_DEMO_EPOCHS:-40}"
GRID="${JWM_DEMO_GRID:-2}"
EPISODES="${JWM_DEMO_EPISODES:-96}"
EVAL_RANKS="${JWM_DEMO_EVAL_RANKS:-1}"
DATA="${JWM_DEMO_DATA:-192}"
[[ "$DATA" =~ ^[1-9][0-9]*$ ]] || { echo "demo.sh: JWM_DEMO_DATA='$DATA': expected a positive integer" >&2; exit 2; }
[[ "$EVAL_RANKS" =~ ^[0-9]+$ ]] || { echo "demo.sh: JWM_DEMO_EVAL_RANKS='$EVAL_RANKS': expected 0 or a positive integer" >&2; exit 2; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_WAIT_POLICY=passive
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" -j "$(nproc)"
T0=$(date +%s)  # the job: install and build are timed by the caller
ROOT="$(pwd)"
PY=/usr/bin/python3  # Debian's, with the packages install-deps.sh installs (matplotlib)
JWM="$ROOT/$BUILD/tools/jwm"
CONFIG="$(pwd)/configs/train/wall_cpu.yaml"
mkdir -p "$WORK"
cd "$WORK"
echo "== 1/5 generate a Wall dataset ($DATA episodes x 50 steps) on 2 MPI ranks"
[ -f wall.h5 ] || mpirun --oversubscribe -np 2 "$JWM" gen-data --env wall --episodes "$DATA" --out wall.h5 --seed 1
echo "== 2/5 encode every frame with the built-in encoder (${GRID}x$GRID tokens) into a feature cache on 2 MPI ranks"
CACHE="wall_pyramid_g$GRID.h5"
[ -f "$CACHE" ] || mpirun --oversubscribe -np 2 "$JWM" cache --data wall.h5 --out "$CACHE" --encoder pyramid --grid "$GRID"
echo "== 3/5 train the CPU-scale predictor on 2 MPI ranks ($EPOCHS epochs; $EVAL_RANKS evaluation rank(s) beside them)"
if [ -e train/checkpoints/latest ]; then
  echo "   (run directory exists: reusing its latest checkpoint; delete $WORK/train to retrain)"
else
  mpirun --oversubscribe -np $((2 + EVAL_RANKS)) "$JWM" train --config "$CONFIG" --run-dir train \
    --set data.cache="$CACHE" --set predictor.grid_h="$GRID" --set predictor.grid_w="$GRID" \
    --set optimization.epochs="$EPOCHS" --eval-ranks "$EVAL_RANKS"
fi
echo "== 4/5 plan with CEM (L2, 300 x 30, H = 6) on $EPISODES Wall episodes on 2 MPI ranks"
mpirun --oversubscribe -np 2 "$JWM" eval --checkpoint train/checkpoints/latest --env wall --out eval \
  --set episodes="$EPISODES"
echo "== 5/5 plots and one episode video"
"$JWM" eval --checkpoint train/checkpoints/latest --env wall --out eval_video --set episodes=1 \
  --set video_dir=video --quiet
"$PY" "$ROOT/scripts/plot_run.py" train --eval eval --out plots
T1=$(date +%s)
echo "== results ($WORK/eval/eval.csv)"
cat eval/eval.csv
"$PY" - eval/eval.csv "$((T1 - T0))" <<'PY'
import csv, sys
r = next(csv.DictReader(open(sys.argv[1])))
s, se, n, t = 100 * float(r["episode_success"]), 100 * float(r["episode_success_se"]), r["episodes"], int(sys.argv[2])
print(f"Wall success {s:.1f} % +- {se:.1f} over {n} episodes (target >= 60 %: {'met' if s >= 60 else 'MISSED'}); "
      f"plan {float(r['ep_plan_time']):.2f} s per episode; job {t // 60} min {t % 60} s (target < 20 min: "
      f"{'met' if t < 1200 else 'MISSED'}; install and build not counted)")
PY
echo "plots: $WORK/plots/{loss,val_rollout,success}.png; video: $WORK/video/episode_000000.mp4"
