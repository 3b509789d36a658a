#!/usr/bin/env bash
# test_eval_all_envs.sh — the whole pipeline on every simulated task besides Wall (test_train*.sh cover Wall):
# gen-data → cache → `jwm train` with the task's CPU-scale run config (configs/train/<env>_cpu.yaml) → `jwm eval`
# and `jwm sweep` on the trained checkpoint under `mpirun -np 2`. Tiny sizes: this checks that the configs,
# dimensions, goal sources (random, dataset replay for Push-T, scripted expert for tabletop) and output tables
# fit together, not what success the models reach. Then the DROID-style path (configs/train/droid_cpu.yaml on an
# imported DROID-layout recording, `jwm action-score`). Also: a task's cache with another task's config is refused
# before training, naming the mismatching dimension.
# Usage: bash test_eval_all_envs.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" eval_all_envs
need_mpirun
MPI="mpirun --oversubscribe -n 2"
# a cheap CEM: 2 episodes of few candidates and iterations
CEM=(--set episodes=2 --set samples=16 --set elites=4 --set iterations=2)

for env in pointmaze pusht tabletop; do
  "$JWM" gen-data --env "$env" --out "$T/$env.h5" --episodes 8 --steps 40 --seed 1 --quiet > "$T/$env.gen.log" 2>&1 \
    || { fail "$env gen-data: $(tail -2 "$T/$env.gen.log")"; continue; }
  "$JWM" cache --data "$T/$env.h5" --out "$T/$env.cache.h5" --encoder pyramid --grid 2 --quiet > "$T/$env.cache.log" 2>&1 \
    || { fail "$env cache: $(tail -2 "$T/$env.cache.log")"; continue; }
  $MPI "$JWM" train --config "$SRC/configs/train/${env}_cpu.yaml" --set data.cache="$T/$env.cache.h5" \
    --set predictor.grid_h=2 --set predictor.grid_w=2 --set optimization.epochs=1 \
    --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4 --set training.val_every=0 \
    --quiet --run-dir "$T/run_$env" > "$T/$env.train.log" 2>&1 \
    || { fail "$env train: $(tail -3 "$T/$env.train.log")"; continue; }
  ck="$T/run_$env/checkpoints/latest"
  [ -f "$ck/model.safetensors" ] && [ -f "$ck/checksums.json" ] || { fail "$env: no checkpoint"; continue; }
  task=$env; extra=()
  [ "$env" = tabletop ] && task=tabletop-reach-wall  # the harder tabletop task; its goal comes from the expert
  [ "$env" = pusht ] && extra=(--set goal_dataset="$T/$env.h5")  # Push-T replays a dataset segment
  $MPI "$JWM" eval --checkpoint "$ck" --env "$task" --out "$T/ev_$env" "${CEM[@]}" "${extra[@]}" --quiet \
    > "$T/$env.eval.log" 2>&1 || { fail "$env eval: $(tail -3 "$T/$env.eval.log")"; continue; }
  $PY - "$T/ev_$env" <<'EOF' && ok "$env: eval of a trained checkpoint on 2 ranks wrote 2 episodes" \
    || fail "$env eval tables: $(cat "$T/ev_$env/eval.csv" "$T/ev_$env/episodes.csv")"
import csv, math, sys
d = sys.argv[1]
ev = list(csv.DictReader(open(d + "/eval.csv")))
eps = list(csv.DictReader(open(d + "/episodes.csv")))
assert len(ev) == 1 and int(ev[0]["episodes"]) == 2, ev
assert sorted(int(e["episode"]) for e in eps) == [0, 1], eps
for e in eps:
    assert e["success"] in ("0", "1") and math.isfinite(float(e["final_dist"])) and float(e["plan_seconds"]) > 0, e
EOF
  $MPI "$JWM" sweep --checkpoints "$T/run_$env/checkpoints/epoch-*" --planners cem,cmaes --objectives L2 \
    --set env="$task" "${CEM[@]}" "${extra[@]}" --out "$T/sw_$env" > "$T/$env.sweep.log" 2>&1 \
    || { fail "$env sweep: $(tail -3 "$T/$env.sweep.log")"; continue; }
  n=$(tail -n +2 "$T/sw_$env/sweep.csv" | wc -l)
  [ "$n" = 2 ] && grep -q "epoch-0001,cem,L2" "$T/sw_$env/sweep.csv" && grep -q "epoch-0001,cmaes,L2" "$T/sw_$env/sweep.csv" && ok "$env: sweep (1 checkpoint x cem, cmaes) on 2 ranks" \
    || fail "$env sweep table has $n rows: $(cat "$T/sw_$env/sweep.csv")"
done

# DROID-style: the tabletop arm recorded in the DROID raw layout → import-droid → cache → train with
# configs/train/droid_cpu.yaml → the offline action score on 2 ranks (the same table as on 1: rank-count independent)
if "$JWM" gen-data --env tabletop --format droid --out "$T/droid_raw" --episodes 6 --steps 30 --seed 1 --quiet \
     > "$T/droid.gen.log" 2>&1 \
   && "$JWM" import-droid --in "$T/droid_raw" --out "$T/droid.h5" --quiet > "$T/droid.imp.log" 2>&1 \
   && "$JWM" cache --data "$T/droid.h5" --out "$T/droid.cache.h5" --encoder pyramid --grid 2 --quiet \
     > "$T/droid.cache.log" 2>&1; then
  if $MPI "$JWM" train --config "$SRC/configs/train/droid_cpu.yaml" --set data.cache="$T/droid.cache.h5" \
       --set optimization.epochs=1 --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4 \
       --set training.val_every=0 --quiet --run-dir "$T/run_droid" > "$T/droid.train.log" 2>&1; then
    $MPI "$JWM" action-score --checkpoint "$T/run_droid/checkpoints/latest" --data "$T/droid.h5" --out "$T/as2" \
      --episodes 3 > "$T/as2.log" 2>&1 || fail "droid action-score on 2 ranks: $(tail -3 "$T/as2.log")"
    "$JWM" action-score --checkpoint "$T/run_droid/checkpoints/latest" --data "$T/droid.h5" --out "$T/as1" \
      --episodes 3 > "$T/as1.log" 2>&1 || fail "droid action-score on 1 rank: $(tail -3 "$T/as1.log")"
    $PY - "$T/as2/action_score.csv" <<'EOF2' && ok "droid: action score of a droid_cpu.yaml checkpoint" \
      || fail "droid action_score.csv: $(cat "$T/as2/action_score.csv")"
import csv, math, sys
lines = open(sys.argv[1]).read().splitlines()
rows = list(csv.DictReader([l for l in lines if not l.startswith("#")]))
assert [int(r["episode"]) for r in rows] == [0, 1, 2], rows
for r in rows:
    xyz, tot = float(r["ep_end_dist_xyz"]), float(r["ep_end_dist"])
    assert math.isfinite(tot) and 0 <= xyz <= tot, r
score = float(lines[-1].rsplit("action score", 1)[1])
mean_xyz = sum(float(r["ep_end_dist_xyz"]) for r in rows) / 3
assert abs(score - max(0.0, 800 * (0.1 - mean_xyz))) < 1e-2, (score, mean_xyz)
EOF2
    cmp -s "$T/as1/action_score.csv" "$T/as2/action_score.csv" && ok "droid: action score identical on 1 and 2 ranks" \
      || fail "droid: action score differs between 1 and 2 ranks"
  else
    fail "droid train: $(tail -3 "$T/droid.train.log")"
  fi
else
  fail "droid data: $(tail -2 "$T"/droid.*.log)"
fi

# another task's config on this cache: refused before training, naming the dimension
err=$("$JWM" train --config "$SRC/configs/train/wall_cpu.yaml" --set data.cache="$T/tabletop.cache.h5" \
  --set predictor.grid_h=2 --set predictor.grid_w=2 --run-dir "$T/run_bad" 2>&1) && fail "wall config on a tabletop cache exited 0"
echo "$err" | grep -q "action dim 7 x data.frameskip 5 = 35 does not match predictor.action_dim = 10" \
  && ok "wall config on a tabletop cache refused" || fail "mismatch: $err"
[ -e "$T/run_bad" ] && fail "a refused run left a run directory: $(find "$T/run_bad")"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
