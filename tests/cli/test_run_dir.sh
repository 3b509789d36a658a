#!/usr/bin/env bash
# test_run_dir.sh — a run directory belongs to one run (docs/reliability.md "Run directories", Note [Run directory
# ownership] in trainer/run_dir.h) and mismatched launches end (Note [Launch agreement], trainer/cli.cpp). Planted:
#  * --run-dir at a user's directory (train and with --eval-ranks, whose evaluation side must not write either);
#  * a dangling checkpoints/latest, fresh and --resume;
#  * two trainings into one run directory at once (the second is refused, the first ends intact), and a lock file
#    left by a kill -9 (not a lock: --resume continues);
#  * a fresh run over the norm_stats.json of a failed run on another cache; --resume on another cache at the same path;
#  * MPMD launches whose ranks were given different --eval-ranks or --set (before: a hang until killed).
# Each refusal: non-zero exit within the timeout, one jwm error line naming the case, the directory unchanged.
# Usage: bash test_run_dir.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" run_dir
need_mpirun
MPI="mpirun --oversubscribe"

. "$SRC/tests/cli/wall_cache.sh"
wall_cache_make "$T" 24 45 1
mkdir -p "$T/other"
wall_cache_make "$T/other" 24 45 2  # another cache (another dataset seed)
CFG=$(wall_cpu_config "$T") || exit 1
SMALL=(--config "$CFG" --set data.cache="$T/cache.h5" --set predictor.depth=2 --set optimization.epochs=2
       --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4 --set training.val_every=0 --quiet)

tree_sum() { (cd "$1" && find . -type f -o -type l | sort | while read -r f; do
  if [ -L "$f" ]; then echo "$f -> $(readlink "$f")"; else md5sum "$f"; fi; done); }
# refused <want> <dir-that-must-not-change or -> <command...>: exit non-zero (no timeout, no signal), one jwm error
# line containing <want>, and <dir> byte-identical afterwards.
refused() {
  local want=$1 dir=$2 before="" rc lines; shift 2
  [ "$dir" != - ] && before=$(tree_sum "$dir")
  timeout 120 "$@" > "$T/out" 2> "$T/err"
  rc=$?
  if [ $rc = 0 ]; then fail "$*: exited 0"; return; fi
  [ $rc -ge 124 ] && fail "$*: exit $rc (hang or crash)"
  lines=$(grep -c '^jwm: error:' "$T/err")
  [ "$lines" -ge 1 ] || fail "$*: no jwm error line: $(tail -3 "$T/err")"
  # under mpirun every rank prints the agreed line (the other ranks name the rank it came from): one message
  [ "$(grep '^jwm: error:' "$T/err" | sed -E 's/^jwm: error: rank [0-9]+: /jwm: error: /' | sort -u | wc -l)" = 1 ] || fail "$*: more than one distinct error: $(cat "$T/err")"
  grep -q -- "$want" "$T/err" && ok "refused: $(grep -m1 '^jwm: error:' "$T/err")" \
    || fail "$*: error lacks '$want': $(grep '^jwm: error:' "$T/err")"
  [ "$dir" = - ] || [ "$(tree_sum "$dir")" = "$before" ] || fail "$*: changed $dir"
}

# ---- a user's directory: refused, nothing written (before: config.json overwritten, train.jsonl rewritten)
mkdir -p "$T/user"
echo "my notes" > "$T/user/notes.txt"
echo '{"step": 0, "mine": true}' > "$T/user/train.jsonl"
refused "an existing directory jwm did not create (no run.json" "$T/user" "$JWM" train "${SMALL[@]}" --run-dir "$T/user"
refused "an existing directory jwm did not create" "$T/user" $MPI -n 2 "$JWM" train "${SMALL[@]}" --eval-ranks 1 --run-dir "$T/user"
[ -e "$T/user/eval" ] && fail "the evaluation ranks wrote into a refused run directory"
# an empty directory (made by a job script) is fine
mkdir -p "$T/empty"
"$JWM" train "${SMALL[@]}" --set optimization.epochs=1 --run-dir "$T/empty" > "$T/empty.log" 2>&1 \
  && [ -f "$T/empty/run.json" ] && ok "an empty directory becomes a run directory" || fail "empty run dir: $(tail -3 "$T/empty.log")"

# ---- a reference run; a dangling latest (its checkpoint deleted): fresh run and --resume refused
"$JWM" train "${SMALL[@]}" --run-dir "$T/a" > "$T/a.log" 2>&1 || { echo "FAIL: reference run: $(tail -3 "$T/a.log")"; exit 1; }
grep -q '"identity": "seal:' "$T/a/run.json" && grep -q '"config_hash"' "$T/a/run.json" \
  || fail "run.json lacks the cache identity or config hash: $(cat "$T/a/run.json")"
cp -a "$T/a" "$T/dangle"
rm -rf "$T/dangle/checkpoints/epoch-0002"
refused "checkpoints/latest -> epoch-0002 (a checkpoint that no longer exists)" "$T/dangle" \
  "$JWM" train "${SMALL[@]}" --run-dir "$T/dangle"
refused "checkpoints/latest -> epoch-0002: the checkpoint it points at does not exist" "$T/dangle" \
  "$JWM" train --run-dir "$T/dangle" --resume --quiet
rm "$T/dangle/checkpoints/latest"  # checkpoints without latest: still a run that holds checkpoints
refused "already holds a checkpoint (checkpoints/epoch-0001)" "$T/dangle" "$JWM" train "${SMALL[@]}" --run-dir "$T/dangle"

# ---- two trainings into one directory at once: the second is refused while the first runs, which ends intact
LONG=(--config "$CFG" --set data.cache="$T/cache.h5" --set predictor.depth=2 --set optimization.epochs=40
      --set optimization.iterations_per_epoch=8 --set optimization.global_batch=4 --set training.val_every=0 --quiet)
"$JWM" train "${LONG[@]}" --run-dir "$T/c" > "$T/c.log" 2>&1 &
pid=$!
for i in $(seq 300); do [ -s "$T/c/train.jsonl" ] && break; sleep 0.1; done
[ -s "$T/c/train.jsonl" ] || fail "concurrent: the first training never started: $(tail -3 "$T/c.log")"
refused "in use by another training (pid $pid on" - "$JWM" train "${LONG[@]}" --run-dir "$T/c"
refused "in use by another training" - "$JWM" train --run-dir "$T/c" --resume --quiet
kill -0 $pid 2> /dev/null || fail "concurrent: the first training ended before the second was tried (make it longer)"
kill -TERM $pid  # preempted: checkpoint and exit 0
wait $pid && ok "the first training ended normally" || fail "the first training failed: $(tail -3 "$T/c.log")"
# one writer: steps 0..n-1 once each, in order, and latest is the run's own last checkpoint
$PY -c 'import json,sys; s=[json.loads(l)["step"] for l in open(sys.argv[1])]; sys.exit(s != list(range(len(s))))' \
  "$T/c/train.jsonl" || fail "concurrent: train.jsonl is not one run's steps 0..n-1"
n=$(wc -l < "$T/c/train.jsonl")
grep -q "\"global_step\": $n," "$T/c/checkpoints/latest/trainer_state.json" \
  || fail "concurrent: latest is not at the first run's step $n: $(grep global_step "$T/c/checkpoints/latest/trainer_state.json")"

# ---- a lock left by kill -9 is no lock: --resume continues
"$JWM" train "${LONG[@]}" --run-dir "$T/k" > "$T/k.log" 2>&1 &
pid=$!
for i in $(seq 600); do [ -e "$T/k/checkpoints/latest" ] && break; sleep 0.1; done
kill -9 $pid; wait $pid 2> /dev/null
grep -q "pid $pid on" "$T/k/run.lock" || fail "run.lock does not name the killed holder: $(cat "$T/k/run.lock")"
"$JWM" train --run-dir "$T/k" --resume --quiet > "$T/k2.log" 2>&1 && ok "resume after kill -9: the stale lock file is no lock" \
  || fail "resume after kill -9: $(tail -3 "$T/k2.log")"

# ---- a failed run on another cache leaves its norm_stats.json: a fresh run on this cache must not reuse it
BAD=(--config "$CFG" --set data.cache="$T/other/cache.h5" --set predictor.depth=2 --set optimization.epochs=2
     --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4 --set training.val_every=0
     --set optimization.lr=1e30 --set optimization.clip_grad=0 --quiet)
"$JWM" train "${BAD[@]}" --run-dir "$T/s" > "$T/s.log" 2>&1 && fail "the diverging run exited 0"
[ -f "$T/s/norm_stats.json" ] && [ ! -e "$T/s/checkpoints/latest" ] \
  || fail "setup: expected norm_stats.json and no checkpoint after the failed run: $(ls -R "$T/s")"
refused "belongs to a run on another cache" "$T/s" "$JWM" train "${SMALL[@]}" --run-dir "$T/s"
# the same run again (same config and cache) may start over: it fails the same way, not on the directory
"$JWM" train "${BAD[@]}" --run-dir "$T/s" > "$T/s2.log" 2>&1
grep -q "not finite" "$T/s2.log" && ok "the same run restarts in its directory" || fail "restart of the same run: $(tail -2 "$T/s2.log")"

# ---- --resume on another cache at the same path
cp "$T/cache.h5" "$T/swap.h5"
"$JWM" train "${SMALL[@]}" --set data.cache="$T/swap.h5" --run-dir "$T/r" --stop-after-steps 2 > "$T/r.log" 2>&1 \
  || fail "swap: first run: $(tail -3 "$T/r.log")"
cp "$T/other/cache.h5" "$T/swap.h5"
refused "is not the cache this run was trained on" "$T/r" "$JWM" train --run-dir "$T/r" --resume --quiet
cp "$T/cache.h5" "$T/swap.h5"  # the same content again: accepted
"$JWM" train --run-dir "$T/r" --resume --quiet > "$T/r2.log" 2>&1 && ok "resume on the original cache" \
  || fail "resume on the original cache: $(tail -3 "$T/r2.log")"

# ---- MPMD launches with different job-shaping options: every rank ends, naming the option (before: a hang)
refused "rank 1 was launched with --eval-ranks = 1, rank 0 with 0" - \
  $MPI -np 1 "$JWM" train "${SMALL[@]}" --run-dir "$T/m" : -np 1 "$JWM" train "${SMALL[@]}" --run-dir "$T/m" --eval-ranks 1
refused "rank 1 was launched with the resolved config" - \
  $MPI -np 1 "$JWM" train "${SMALL[@]}" --run-dir "$T/m" : -np 1 "$JWM" train "${SMALL[@]}" --set optimization.lr=1e-3 --run-dir "$T/m"
refused "rank 1 was launched with --stop-after-steps = 2" - \
  $MPI -np 1 "$JWM" train "${SMALL[@]}" --run-dir "$T/m" : -np 1 "$JWM" train "${SMALL[@]}" --run-dir "$T/m" --stop-after-steps 2
[ -e "$T/m" ] && fail "a refused launch created its run directory"
# the same for jwm eval (Note [Launch agreement], comm/comm.h): ranks given other keys or budgets would share
# one output directory with two configurations
EV=(eval --oracle --env wall --set samples=8 --set elites=2 --set iterations=1 --quiet)
refused "eval: rank 1 was launched with episodes = 3, rank 0 with 2" - \
  $MPI -np 1 "$JWM" "${EV[@]}" --set episodes=2 --out "$T/ev" : -np 1 "$JWM" "${EV[@]}" --set episodes=3 --out "$T/ev"
refused "eval: rank 1 was launched with --stop-after = 1, rank 0 with -1" - \
  $MPI -np 1 "$JWM" "${EV[@]}" --set episodes=2 --out "$T/ev" : -np 1 "$JWM" "${EV[@]}" --set episodes=2 --out "$T/ev" --stop-after 1
[ -e "$T/ev/eval_config.json" ] && fail "a refused eval launch wrote its eval_config.json"

echo "$fails failure(s)"
[ "$fails" = 0 ]
