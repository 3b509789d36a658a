#!/usr/bin/env bash
# test_train.sh — `jwm train` end to end on a small Wall cache (gen-data + cache with the pyramid encoder):
# np=2 training with validation and per-epoch checkpoints; --resume after a stop is bit-identical to the
# uninterrupted run; SIGUSR1 (via mpirun) and SIGTERM (one process) finish the step, checkpoint, exit 0 and
# resume bit-identically; a kill -9 inside the checkpoint write resumes from the previous good checkpoint;
# NaN stops naming the step without touching the last checkpoint; a mid-epoch resume's epochs.csv row covers the
# whole epoch; a resume whose train.jsonl rewrite fails (a full disk) is an error that keeps the log; bad input (config/cache mismatch,
# unwritable run dir, corrupt checkpoint, existing run) gives a one-line error, non-zero exit, nothing written.
# Usage: bash test_train.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" train
MPI="mpirun --oversubscribe -n 2"

. "$SRC/tests/cli/wall_cache.sh"
wall_cache_make "$T" 24 45 1

CFG=$(wall_cpu_config "$T") || exit 1
SMALL=(--set data.cache="$T/cache.h5" --set predictor.depth=2 --set optimization.epochs=2
       --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4 --set training.val_every=2
       --set training.val_batch=2)

# losses of train.jsonl, one line per step (exact decimal text of the doubles)
losses() { $PY -c 'import json,sys; [print(json.loads(l)["step"], repr(json.loads(l)["loss"])) for l in open(sys.argv[1])]' "$1"; }

# ---- uninterrupted np=2 run
if $MPI "$JWM" train --config "$CFG" "${SMALL[@]}" --run-dir "$T/a" > "$T/a.log" 2>&1; then ok "np 2 train"; else fail "np 2 train: $(tail -5 "$T/a.log")"; fi
grep -q "it/s" "$T/a.log" && grep -q "ETA" "$T/a.log" || fail "no progress line (it/s, ETA)"
grep -q '"optimization"' "$T/a.log" || fail "resolved config not printed"
[ -f "$T/a/config.json" ] || fail "config.json not saved in the run dir"
[ "$(wc -l < "$T/a/train.jsonl")" = 6 ] || fail "train.jsonl: expected 6 records, got $(wc -l < "$T/a/train.jsonl")"
[ "$(wc -l < "$T/a/epochs.csv")" = 3 ] || fail "epochs.csv: expected header + 2 rows"
[ -s "$T/a/val.jsonl" ] && grep -q copy_l2 "$T/a/val.jsonl" || fail "no validation records with the copy baseline"
for e in epoch-0001 epoch-0002; do
  for f in model.safetensors norm_stats.json model.json optim.safetensors trainer_state.json; do
    [ -f "$T/a/checkpoints/$e/$f" ] || fail "missing $e/$f"
  done
done
[ "$(readlink "$T/a/checkpoints/latest")" = epoch-0002 ] || fail "latest -> $(readlink "$T/a/checkpoints/latest")"
losses "$T/a/train.jsonl" > "$T/a.loss"

# ---- stop after 4 steps (mid-epoch 2), resume: bit-identical losses
$MPI "$JWM" train --config "$CFG" "${SMALL[@]}" --run-dir "$T/b" --stop-after-steps 4 > "$T/b1.log" 2>&1 || fail "stopped run exit status: $(tail -3 "$T/b1.log")"
[ "$(readlink "$T/b/checkpoints/latest")" = step-00000004 ] || fail "stop: latest -> $(readlink "$T/b/checkpoints/latest")"
$MPI "$JWM" train --run-dir "$T/b" --resume > "$T/b2.log" 2>&1 || fail "resume: $(tail -3 "$T/b2.log")"
losses "$T/b/train.jsonl" > "$T/b.loss"
cmp -s "$T/a.loss" "$T/b.loss" && ok "stop + resume bit-identical" || fail "resume differs: $(diff "$T/a.loss" "$T/b.loss" | head -4)"
cmp -s "$T/a/checkpoints/epoch-0002/model.safetensors" "$T/b/checkpoints/epoch-0002/model.safetensors" \
  || fail "final parameters differ after resume"
# the epochs.csv row of the epoch resumed mid-way covers the whole epoch (3 steps, the same means as run a: its
# first step comes from train.jsonl); before, it covered the resumed steps only (2 of 3)
epoch_rows() { cut -d, -f1-8 "$1"; }
[ "$(epoch_rows "$T/a/epochs.csv")" = "$(epoch_rows "$T/b/epochs.csv")" ] && ok "resumed epochs.csv rows cover the whole epoch" \
  || fail "epochs.csv after a mid-epoch resume differs: $(diff <(epoch_rows "$T/a/epochs.csv") <(epoch_rows "$T/b/epochs.csv") | head -4)"

# ---- SIGUSR1 through mpirun (forwarded to the ranks): finish the step, checkpoint, exit 0, resume identical
LONG=(--set data.cache="$T/cache.h5" --set predictor.depth=2 --set optimization.epochs=40
      --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4 --set training.val_every=0)
$MPI "$JWM" train --config "$CFG" "${LONG[@]}" --run-dir "$T/c" > "$T/c1.log" 2>&1 &
pid=$!
for i in $(seq 1 100); do [ -s "$T/c/train.jsonl" ] && [ "$(wc -l < "$T/c/train.jsonl")" -ge 5 ] && break; sleep 0.2; done
kill -USR1 $pid
wait $pid && ok "SIGUSR1: exit 0" || fail "SIGUSR1: exit status $? $(tail -3 "$T/c1.log")"
grep -q "stopping after step" "$T/c1.log" || fail "SIGUSR1: no stop message"
n=$(wc -l < "$T/c/train.jsonl")
[ "$n" -lt 120 ] || fail "SIGUSR1 did not stop the run early"
$MPI "$JWM" train --run-dir "$T/c" --resume --stop-after-steps 3 > "$T/c2.log" 2>&1 || fail "resume after SIGUSR1"
$MPI "$JWM" train --config "$CFG" "${LONG[@]}" --run-dir "$T/c_ref" --stop-after-steps $((n + 3)) > "$T/cr.log" 2>&1
losses "$T/c/train.jsonl" > "$T/c.loss"; losses "$T/c_ref/train.jsonl" > "$T/cr.loss"
cmp -s "$T/c.loss" "$T/cr.loss" && ok "SIGUSR1 + resume bit-identical" || fail "SIGUSR1 resume differs: $(diff "$T/c.loss" "$T/cr.loss" | head -4)"

# ---- SIGTERM to a single-process run
"$JWM" train --config "$CFG" "${LONG[@]}" --run-dir "$T/d" > "$T/d.log" 2>&1 &
pid=$!
for i in $(seq 1 100); do [ -s "$T/d/train.jsonl" ] && break; sleep 0.2; done
kill -TERM $pid
wait $pid && ok "SIGTERM: exit 0" || fail "SIGTERM: exit status $?"
[ -n "$(readlink "$T/d/checkpoints/latest")" ] || fail "SIGTERM: no checkpoint"

# ---- kill -9 inside the second epoch's checkpoint write: resume from epoch-0001, same result as run a
JWM_TRAIN_CRASH_IN_CHECKPOINT=epoch-0002 $MPI "$JWM" train --config "$CFG" "${SMALL[@]}" --run-dir "$T/e" > "$T/e1.log" 2>&1 \
  && fail "crash run exited 0"
[ "$(readlink "$T/e/checkpoints/latest")" = epoch-0001 ] || fail "after kill -9: latest -> $(readlink "$T/e/checkpoints/latest")"
[ -d "$T/e/checkpoints/epoch-0002" ] && fail "half-written epoch-0002 looks complete"
$MPI "$JWM" train --run-dir "$T/e" --resume > "$T/e2.log" 2>&1 || fail "resume after kill -9: $(tail -3 "$T/e2.log")"
losses "$T/e/train.jsonl" > "$T/e.loss"
cmp -s "$T/a.loss" "$T/e.loss" && ok "kill -9 mid-checkpoint: resumed bit-identically" || fail "kill -9 resume differs"

# ---- NaN: stop naming the step, last good checkpoint untouched
"$JWM" train --config "$CFG" "${SMALL[@]}" --set optimization.iterations_per_epoch=1 --set optimization.lr=1e30 \
  --set optimization.clip_grad=0 --set training.val_every=0 --run-dir "$T/n" > "$T/n.log" 2>&1 && fail "NaN run exited 0"
grep -q "jwm: error: .*step [0-9]*: .*not finite" "$T/n.log" && ok "NaN diagnostic: $(grep 'jwm: error' "$T/n.log")" \
  || fail "NaN: $(tail -2 "$T/n.log")"
[ "$(readlink "$T/n/checkpoints/latest")" = epoch-0001 ] || fail "NaN: latest -> $(readlink "$T/n/checkpoints/latest")"

# ---- bad input
err=$("$JWM" train --config "$CFG" "${SMALL[@]}" --set predictor.encoder_dim=16 --set predictor.embed_dim=48 \
  --run-dir "$T/bad1" 2>&1) && fail "cache mismatch exited 0"
echo "$err" | grep -q "cache.h5: feature width 12 does not match predictor.encoder_dim = 16" && ok "mismatch: $err" \
  || fail "mismatch message: $err"
[ -e "$T/bad1/checkpoints/latest" ] && fail "mismatch run wrote a checkpoint"
err=$("$JWM" train --config "$CFG" "${SMALL[@]}" --set optimization.lrate=1 --run-dir "$T/bad2" 2>&1) && fail "unknown key exited 0"
echo "$err" | grep -q "unknown key 'optimization.lrate' (closest valid key: 'optimization.lr')" || fail "unknown key: $err"
touch "$T/file"
err=$("$JWM" train --config "$CFG" "${SMALL[@]}" --run-dir "$T/file/run" 2>&1) && fail "unwritable run dir exited 0"
echo "$err" | grep -q "cannot create run directory" || fail "unwritable run dir: $err"
err=$("$JWM" train --config "$CFG" "${SMALL[@]}" --run-dir "$T/a" 2>&1) && fail "existing run without --resume exited 0"
echo "$err" | grep -q "already holds a checkpoint" || fail "existing run: $err"
cp -r "$T/a" "$T/corrupt"
before=$(cd "$T/corrupt" && find . -type f | sort | xargs md5sum)
head -c 100 "$T/a/checkpoints/epoch-0002/model.safetensors" > "$T/corrupt/checkpoints/epoch-0002/model.safetensors"
before=$(cd "$T/corrupt" && find . -type f | sort | xargs md5sum)
err=$("$JWM" train --run-dir "$T/corrupt" --resume 2>&1) && fail "corrupt checkpoint exited 0"
echo "$err" | grep -q "model.safetensors" && ok "corrupt checkpoint: $err" || fail "corrupt checkpoint: $err"
after=$(cd "$T/corrupt" && find . -type f | sort | xargs md5sum)
[ "$before" = "$after" ] || fail "corrupt resume modified the run directory"

# ---- a resume whose rewrite of train.jsonl fails (a nearly full disk: here an 8 MiB file-size limit with SIGXFSZ
# ignored, so write(2) fails with EFBIG as it would with ENOSPC, and a log padded to 12 MB with records of epoch 0;
# below about 4 MiB Open MPI's own shared-memory segments fail first): one-line error, exit 1, the log intact. Before, the unchecked rewrite was renamed over train.jsonl and
# the records before the checkpoint were lost.
"$JWM" train --config "$CFG" "${SMALL[@]}" --run-dir "$T/full" --stop-after-steps 4 --quiet > /dev/null 2>&1 || fail "full: first run"
$PY - "$T/full/train.jsonl" <<'PY'
import json, sys
p = sys.argv[1]
real = open(p).read()
pad = "".join(json.dumps({"step": 0, "epoch": 0, "pad": "x" * 1000}) + "\n" for _ in range(12000))
open(p, "w").write(pad + real)
PY
log0=$(md5sum < "$T/full/train.jsonl")
(trap '' XFSZ; ulimit -f 8192; exec "$JWM" train --run-dir "$T/full" --resume --quiet) > /dev/null 2> "$T/full.err"
rc=$?
[ $rc = 1 ] || fail "full disk resume: exit $rc, expected 1: $(cat "$T/full.err")"
[ "$(wc -l < "$T/full.err")" = 1 ] && grep -q "train.jsonl.partial: write failed" "$T/full.err" \
  && ok "full disk resume: $(cat "$T/full.err")" || fail "full disk resume: $(cat "$T/full.err")"
[ "$(md5sum < "$T/full/train.jsonl")" = "$log0" ] || fail "full disk resume changed train.jsonl ($(wc -l < "$T/full/train.jsonl") records left)"
[ -e "$T/full/train.jsonl.partial" ] && fail "full disk resume left train.jsonl.partial"

echo "$fails failure(s)"
[ "$fails" = 0 ]
