#!/usr/bin/env bash
# test_train_eval_ranks.sh — `jwm train --eval-ranks K` on a small Wall cache: np=3 with one evaluation rank
# writes one eval/epochs.csv row per epoch with plausible values and trains bit-identically to an np=2 run
# without evaluation ranks (same global batch); an evaluation that falls behind skips to the newest epoch and
# says so; a failure on the evaluation side stops training and reaches every rank (non-zero exit); SIGUSR1
# stops both sides with exit 0 and --resume evaluates the epoch the stopped job left; bad --eval-ranks values
# give a one-line error before anything is written.
# Usage: bash test_train_eval_ranks.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" evalranks
BG=
CLI_CLEANUP='[ -n "$BG" ] && kill -9 $BG 2>/dev/null'
MPI="mpirun --oversubscribe"

. "$SRC/tests/cli/wall_cache.sh"
wall_cache_make "$T" 24 45 1

CFG=$(wall_cpu_config "$T") || exit 1
SMALL=(--set data.cache="$T/cache.h5" --set predictor.depth=2 --set optimization.epochs=2
       --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4 --set training.val_every=2
       --set training.val_batch=2)
# a cheap planner: 2 episodes of one replan each (env and its defaults from the cache: wall)
EVAL=(--set eval.episodes=2 --set eval.samples=16 --set eval.elites=4 --set eval.iterations=2)
losses() { $PY -c 'import json,sys; [print(json.loads(l)["step"], repr(json.loads(l)["loss"])) for l in open(sys.argv[1])]' "$1"; }

# ---- np=2 without evaluation ranks vs np=3 with one: same training, one table row per epoch
$MPI -n 2 "$JWM" train --config "$CFG" "${SMALL[@]}" --run-dir "$T/ref" > "$T/ref.log" 2>&1 || fail "np 2 train: $(tail -3 "$T/ref.log")"
$MPI -n 3 "$JWM" train --config "$CFG" "${SMALL[@]}" "${EVAL[@]}" --eval-ranks 1 --run-dir "$T/a" > "$T/a.log" 2>&1 \
  && ok "np 3 --eval-ranks 1: exit 0" || fail "np 3 --eval-ranks 1: $(tail -5 "$T/a.log")"
grep -q "training: 2 rank(s)" "$T/a.log" || fail "expected 2 training ranks: $(grep training: "$T/a.log")"
cmp -s "$T/ref/checkpoints/epoch-0002/model.safetensors" "$T/a/checkpoints/epoch-0002/model.safetensors" \
  && ok "final parameters bit-identical to the np=2 run" || fail "final parameters differ from the np=2 run"
cmp -s "$T/ref/checkpoints/epoch-0002/optim.safetensors" "$T/a/checkpoints/epoch-0002/optim.safetensors" \
  || fail "optimizer state differs from the np=2 run"
[ "$(losses "$T/ref/train.jsonl")" = "$(losses "$T/a/train.jsonl")" ] || fail "losses differ from the np=2 run"
# ---- the demo's plots (scripts/plot_run.py) from this real run: three PNGs; a damaged input names its file
png() { [ -s "$1" ] && [ "$(head -c 8 "$1" | od -An -tx1 | tr -d ' \n')" = 89504e470d0a1a0a ]; }
if $PY "$SRC/scripts/plot_run.py" "$T/a" --out "$T/plots" > "$T/plot.log" 2>&1; then
  png "$T/plots/loss.png" && png "$T/plots/val_rollout.png" && png "$T/plots/success.png" \
    && ok "plot_run.py: loss, val_rollout, success PNGs" || fail "plot_run.py outputs: $(ls -l "$T/plots")"
else
  fail "plot_run.py: $(tail -3 "$T/plot.log")"
fi
mkdir -p "$T/badrun" && cp "$T/a/train.jsonl" "$T/badrun/" && head -c 50 "$T/a/val.jsonl" > "$T/badrun/val.jsonl"
err=$($PY "$SRC/scripts/plot_run.py" "$T/badrun" --out "$T/badplots" 2>&1) && fail "plot_run.py on a truncated val.jsonl exited 0"
[ "$(echo "$err" | wc -l)" = 1 ] && echo "$err" | grep -q "badrun/val.jsonl:1: not a JSON line" \
  && ok "plot_run.py bad input: $err" || fail "plot_run.py bad-input message: $err"
[ ! -e "$T/badplots/val_rollout.png" ] || fail "plot_run.py left a val_rollout.png from a bad input"
TABLE="$T/a/eval/epochs.csv"
if [ -f "$TABLE" ]; then
  head -1 "$TABLE" | grep -q '^epoch,step,checkpoint,episodes,episode_success,episode_success_se,.*,ep_end_dist,.*,seconds$' \
    || fail "epochs.csv header: $(head -1 "$TABLE")"
  # epoch, step, episodes = 2, success in [0, 1], 0 <= se <= 0.5, finite end distance >= 0, seconds > 0
  $PY - "$TABLE" <<'EOF' && ok "eval/epochs.csv: $(tail -n +2 "$TABLE" | cut -d, -f1,2,4,5,6,8,13 | tr '\n' ' ')" || fail "epochs.csv rows: $(cat "$TABLE")"
import csv, math, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert [int(r["epoch"]) for r in rows] == [1, 2], rows
assert [int(r["step"]) for r in rows] == [3, 6], rows
for r in rows:
    assert int(r["episodes"]) == 2
    s, se, d, sec = float(r["episode_success"]), float(r["episode_success_se"]), float(r["ep_end_dist"]), float(r["seconds"])
    assert s in (0.0, 0.5, 1.0) and 0 <= se <= 0.5 and math.isfinite(d) and d >= 0 and sec > 0, r
    assert r["checkpoint"].endswith("eval/epoch-%04d" % int(r["epoch"])), r
EOF
else
  fail "no eval/epochs.csv"
fi
for e in 1 2; do
  [ "$(wc -l < "$T/a/eval/epoch-000$e/episodes.csv" 2>/dev/null)" = 3 ] || fail "eval/epoch-000$e/episodes.csv: expected header + 2 episodes"
done
[ "$(grep -c '^eval epoch [12]: success' "$T/a.log")" = 2 ] || fail "no per-epoch eval lines: $(grep eval "$T/a.log")"
[ -s "$T/a/eval/config.json" ] || fail "eval/config.json not written"

# ---- evaluation slower than training: it skips to the newest epoch and says so; the last epoch is evaluated
SLOW=(--set data.cache="$T/cache.h5" --set predictor.depth=1 --set optimization.epochs=6
      --set optimization.iterations_per_epoch=1 --set optimization.global_batch=2 --set training.val_every=0
      --set eval.episodes=2 --set eval.samples=48 --set eval.elites=4 --set eval.iterations=6)
$MPI -n 3 "$JWM" train --config "$CFG" "${SLOW[@]}" --eval-ranks 1 --run-dir "$T/s" > "$T/s.log" 2>&1 \
  || fail "slow-eval run: $(tail -5 "$T/s.log")"
if grep -q "eval: fell behind training: skipped epochs" "$T/s.log"; then
  ok "$(grep 'fell behind' "$T/s.log" | head -1)"
  evaluated=$(tail -n +2 "$T/s/eval/epochs.csv" | cut -d, -f1 | tr '\n' ' ')
  skipped=$(grep -o 'skipped epochs [0-9]*\.\.[0-9]*' "$T/s.log" | sed 's/skipped epochs //')
  $PY - "$evaluated" "$skipped" <<'EOF' || fail "evaluated epochs [$evaluated] and skipped [$skipped] do not partition 1..6"
import sys
ev = [int(x) for x in sys.argv[1].split()]
sk = [e for r in sys.argv[2].split() for e in range(int(r.split("..")[0]), int(r.split("..")[1]) + 1)]
assert ev[-1] == 6 and sorted(ev + sk) == list(range(1, 7)), (ev, sk)
EOF
else
  fail "evaluation never fell behind 6 one-step epochs (table: $(cut -d, -f1 "$T/s/eval/epochs.csv" | tr '\n' ' '))"
fi

# ---- the evaluation side fails (unreadable goal dataset): training stops early, every rank fails with the cause
BAD=(--set data.cache="$T/cache.h5" --set predictor.depth=1 --set optimization.epochs=200
     --set optimization.iterations_per_epoch=1 --set optimization.global_batch=2 --set training.val_every=0
     --set eval.env=pusht --set "eval.goal_dataset=$T/missing.h5" --set eval.episodes=1)
$MPI -n 3 "$JWM" train --config "$CFG" "${BAD[@]}" --eval-ranks 1 --run-dir "$T/f" > "$T/f.log" 2>&1 && fail "eval failure: exit 0"
# the first epoch evaluated fails; which one that is depends on timing (an evaluation rank that starts after
# training has passed epoch 1 skips ahead to the newest checkpoint), so any epoch-NNNN, the same on all 3 ranks
[ "$(grep -c "jwm: error: .*evaluation of .*epoch-[0-9]\{4\}.*missing.h5" "$T/f.log")" = 3 ] \
  && ok "eval failure on all 3 ranks: $(grep -m1 'jwm: error' "$T/f.log")" || fail "eval failure message: $(grep error "$T/f.log")"
grep -q "stopping after step .*(the evaluation ranks failed)" "$T/f.log" || fail "training did not stop for the failure"
[ "$(wc -l < "$T/f/train.jsonl")" -lt 200 ] || fail "training ran all 200 steps despite the failed evaluation"

# ---- SIGUSR1 through mpirun (2 training + 2 evaluation ranks): both sides stop, exit 0; --resume evaluates the
# epoch left behind
LONG=(--set data.cache="$T/cache.h5" --set predictor.depth=1 --set optimization.epochs=400
      --set optimization.iterations_per_epoch=1 --set optimization.global_batch=2 --set training.val_every=0
      --set eval.episodes=2 --set eval.samples=16 --set eval.elites=4 --set eval.iterations=2)
$MPI -n 4 "$JWM" train --config "$CFG" "${LONG[@]}" --eval-ranks 2 --run-dir "$T/u" > "$T/u1.log" 2>&1 &
BG=$!
# wait until both sides run (a signal before the ranks arm their routing ends them, by design): up to 120 s, since
# on a loaded machine the 4 oversubscribed ranks took more than the 30 s this waited before
ready=0
for _ in $(seq 1 600); do
  [ -s "$T/u/eval/epochs.csv" ] && [ "$(wc -l < "$T/u/train.jsonl" 2> /dev/null || echo 0)" -ge 3 ] && { ready=1; break; }
  sleep 0.2
done
[ $ready = 1 ] || fail "SIGUSR1: the job was not training and evaluating after 120 s: $(tail -3 "$T/u1.log")"
kill -USR1 $BG
wait $BG && ok "SIGUSR1 with two evaluation ranks: exit 0" || fail "SIGUSR1: exit status $? $(tail -3 "$T/u1.log")"
BG=
grep -q "stopping after step" "$T/u1.log" || fail "SIGUSR1: no stop message"
last=$(readlink "$T/u/checkpoints/latest")  # epoch-NNNN: every step ends a one-iteration epoch
e=$((10#${last#epoch-}))
cut -d, -f1 "$T/u/eval/epochs.csv" | grep -qx "$e" && fail "epoch $e evaluated before the stop (evaluation faster than training?)"
$MPI -n 4 "$JWM" train --run-dir "$T/u" --resume --eval-ranks 2 --stop-after-steps 1 > "$T/u2.log" 2>&1 \
  || fail "resume with --eval-ranks: $(tail -3 "$T/u2.log")"
cut -d, -f1 "$T/u/eval/epochs.csv" | grep -qx "$e" && ok "--resume evaluated $last, left unevaluated by the stopped job" \
  || fail "--resume did not evaluate $last: table $(cut -d, -f1 "$T/u/eval/epochs.csv" | tr '\n' ' ')"
# no --config on resume: the saved eval/config.json (2 episodes), not the default 8
[ "$(grep "^$e," "$T/u/eval/epochs.csv" | cut -d, -f4)" = 2 ] || fail "resumed evaluation did not use eval/config.json"

# ---- bad --eval-ranks: one line (the same on every rank), non-zero exit, nothing written
for args in "-n 2 --eval-ranks 2" "-n 2 --eval-ranks -1" "-n 1 --eval-ranks 1"; do
  # shellcheck disable=SC2086
  $MPI ${args%% --*} "$JWM" train --config "$CFG" "${SMALL[@]}" --${args#* --} --run-dir "$T/bad" > /dev/null 2> "$T/err.txt" \
    && fail "accepted $args"
  grep -q "jwm: error: .*--eval-ranks .*: expected 0\.\.[01] (fewer than the job's [12] rank(s)" "$T/err.txt" \
    || fail "$args: $(cat "$T/err.txt")"
  [ "$(grep 'jwm: error' "$T/err.txt" | sort -u | wc -l)" = 1 ] || fail "$args: more than one distinct error line"
  [ -e "$T/bad" ] && fail "$args: created the run directory"
done
ok "bad --eval-ranks: $(grep -m1 'jwm: error' "$T/err.txt")"
err=$("$JWM" train --config "$CFG" "${SMALL[@]}" --set optimization.epochs=1 --set optimization.iterations_per_epoch=1 \
  --set training.val_every=0 --set eval.window=5 --eval-ranks 0 --run-dir "$T/w0" 2>&1 > /dev/null) \
  || fail "an eval section with --eval-ranks 0 must be ignored: $err"
err=$($MPI -n 2 "$JWM" train --config "$CFG" "${SMALL[@]}" --set eval.window=5 --eval-ranks 1 --run-dir "$T/bad" 2>&1 > /dev/null) \
  && fail "eval.window 5 accepted"
echo "$err" | grep -q "eval.window = 5: expected 1..3" || fail "eval.window: $err"
err=$($MPI -n 2 "$JWM" train --config "$CFG" "${SMALL[@]}" --set eval.planer=cem --eval-ranks 1 --run-dir "$T/bad" 2>&1 > /dev/null) \
  && fail "unknown eval key accepted"
echo "$err" | grep -q "unknown key 'planer'" || fail "unknown eval key: $err"
[ -e "$T/bad" ] && fail "a rejected eval config created the run directory"

echo "$fails failure(s)"
[ "$fails" = 0 ]
