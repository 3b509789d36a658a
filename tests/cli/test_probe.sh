#!/usr/bin/env bash
# test_probe.sh — `jwm probe` end to end on a small generated Wall dataset and its 2x2 pyramid cache (the cpu configs'
# scale): CSV + PNG written, the held-out Wall x/y R² high for both readouts, the same table from --data as from the
# cache's own copy of the state and from a rerun; --checkpoint on a `train --debug` checkpoint probes its k = 1..2
# predictions and the copy-last-frame baseline; bad input is one line, a non-zero exit and no probe.csv.
# Usage: bash test_probe.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" probe

"$JWM" gen-data --env wall --out "$T/wall.h5" --episodes 48 --steps 50 --seed 1 --quiet > "$T/gen.log" 2>&1 \
  || { echo "FAIL: gen-data: $(cat "$T/gen.log")"; exit 1; }
"$JWM" cache --data "$T/wall.h5" --out "$T/cache.h5" --encoder pyramid --grid 2 --quiet > "$T/cache.log" 2>&1 \
  || { echo "FAIL: cache: $(cat "$T/cache.log")"; exit 1; }

if "$JWM" probe --cache "$T/cache.h5" --out "$T/p" --val-fraction 0.25 --quiet > "$T/p.out" 2> "$T/p.err"; then
  ok "probe ran"
else
  echo "FAIL: probe: $(cat "$T/p.err")"; exit 1
fi
head -1 "$T/p/probe.csv" | grep -qx 'source,readout,target,r2,rmse,n,selected' || fail "CSV header: $(head -1 "$T/p/probe.csv")"
[ "$(wc -l < "$T/p/probe.csv")" -eq 5 ] || fail "expected 4 rows (ridge, mlp x x, y): $(cat "$T/p/probe.csv")"
[ "$(head -c 4 "$T/p/probe.png" | od -An -tx1 | tr -d ' \n')" = 89504e47 ] || fail "probe.png is not a PNG"
grep -q '^| features | ridge | ' "$T/p.out" || fail "no stdout table: $(cat "$T/p.out")"
ls "$T/p" | grep -q partial && fail "a temporary file was left in the output directory"
# 12 held-out episodes of 50 frames. Measured on datasets of seeds 1..5 (this one is seed 1): ridge x 0.948-0.963,
# y 0.935-0.949; MLP x 0.988-0.995, y 0.973-0.988 (the cell averages of a Gaussian dot are not linear in its
# position, so the MLP reads it better). The bounds leave ~0.03 below the lowest of the five.
r2() { awk -F, -v s="$1" -v r="$2" -v t="$3" '$1 == s && $2 == r && $3 == t { print $4 }' "$4"; }
for t in x y; do
  ridge=$(r2 features ridge $t "$T/p/probe.csv") mlp=$(r2 features mlp $t "$T/p/probe.csv")
  awk -v v="$ridge" 'BEGIN { exit !(v >= 0.90) }' && ok "ridge $t R² $ridge >= 0.90" || fail "ridge $t R² $ridge < 0.90"
  awk -v v="$mlp" 'BEGIN { exit !(v >= 0.95) }' && ok "mlp $t R² $mlp >= 0.95" || fail "mlp $t R² $mlp < 0.95"
done
awk -F, 'NR > 1 && $6 != 600 { bad = 1 } END { exit bad }' "$T/p/probe.csv" || fail "expected n = 600 held-out frames"
grep -q 'lambda=' "$T/p/probe.csv" && grep -q 'epoch=' "$T/p/probe.csv" || fail "the chosen lambda / epoch are not reported"

# the same states from the trajectory file, and the same numbers from a rerun (the MLP is deterministic for a seed)
"$JWM" probe --cache "$T/cache.h5" --data "$T/wall.h5" --out "$T/pd" --val-fraction 0.25 --quiet > /dev/null 2>&1 \
  || fail "probe --data failed"
cmp -s "$T/p/probe.csv" "$T/pd/probe.csv" && ok "--data gives the same table" || fail "--data differs: $(diff "$T/p/probe.csv" "$T/pd/probe.csv")"
"$JWM" probe --cache "$T/cache.h5" --out "$T/p2" --val-fraction 0.25 --quiet > /dev/null 2>&1 || fail "rerun failed"
cmp -s "$T/p/probe.csv" "$T/p2/probe.csv" && ok "a rerun gives the same table" || fail "rerun differs"

# predictor probes on a seconds-long debug checkpoint (its predictions are poor: only the mechanics are checked)
"$JWM" train --config "$SRC/configs/train/wall_cpu.yaml" --set data.cache="$T/cache.h5" --debug --run-dir "$T/run" \
  --quiet > "$T/train.log" 2>&1 || { echo "FAIL: train --debug: $(tail -3 "$T/train.log")"; exit 1; }
CK="$T/run/checkpoints/latest"
if "$JWM" probe --cache "$T/cache.h5" --checkpoint "$CK" --k 2 --readouts ridge --out "$T/pk" > "$T/pk.out" 2> "$T/pk.err"; then
  ok "probe --checkpoint ran"
else
  fail "probe --checkpoint: $(cat "$T/pk.err")"
fi
for s in features pred_k1 pred_k2 copy_k1 copy_k2; do
  for t in x y; do
    [ -n "$(r2 $s ridge $t "$T/pk/probe.csv")" ] || fail "no $s ridge $t row: $(cat "$T/pk/probe.csv")"
  done
done
grep -q '^pred_k3' "$T/pk/probe.csv" && fail "k = 2 wrote a pred_k3 row"
grep -q 'predictor unrolled from' "$T/pk.err" || fail "no progress line for the unroll: $(cat "$T/pk.err")"
# the held-out episodes default to the checkpoint's validation split (data.split_ratio 0.9, seed 234: 5 episodes)
awk -F, '$1 == "features" && $6 != 250 { bad = 1 } END { exit bad }' "$T/pk/probe.csv" \
  || fail "expected the checkpoint's 5 validation episodes (250 frames): $(cat "$T/pk/probe.csv")"
awk -F, '$1 == "pred_k1" && !($6 > 0) { bad = 1 } END { exit bad }' "$T/pk/probe.csv" || fail "pred_k1 has no rows"
# the copy-last-frame baseline is scored on the same contexts as the predictions
[ "$(awk -F, '$1 ~ /^(pred|copy)_k/ { print $6 }' "$T/pk/probe.csv" | sort -u | wc -l)" -eq 1 ] \
  || fail "pred_k and copy_k rows differ in n: $(cat "$T/pk/probe.csv")"

# bad input: one line naming the problem, non-zero exit, no probe.csv
"$JWM" gen-data --env wall --out "$T/other.h5" --episodes 4 --steps 20 --seed 2 --quiet > /dev/null 2>&1 || fail "gen-data other"
"$JWM" cache --data "$T/other.h5" --out "$T/short.h5" --encoder pyramid --grid 2 --quiet > /dev/null 2>&1 || fail "cache other"
n=0
bad() {  # bad <expected text> <args...>
  local want=$1
  shift
  n=$((n + 1))
  if "$JWM" probe --out "$T/bad$n" "$@" > /dev/null 2> "$T/err"; then fail "accepted: $*"; return; fi
  [ "$(wc -l < "$T/err")" -eq 1 ] || fail "$*: expected one error line, got: $(cat "$T/err")"
  grep -qF -- "$want" "$T/err" || fail "$*: expected '$want' in: $(cat "$T/err")"
  [ -e "$T/bad$n/probe.csv" ] && fail "$*: left a probe.csv"
}
bad "unknown task" --cache "$T/cache.h5" --task pushtt
bad "but the data's env is 'wall'" --cache "$T/cache.h5" --task pusht
bad "is not the dataset --cache" --cache "$T/cache.h5" --data "$T/other.h5"
bad "--k" --cache "$T/cache.h5" --checkpoint "$CK" --k 7
bad "--k" --cache "$T/cache.h5" --checkpoint "$CK" --k 0
bad "--checkpoint" --cache "$T/cache.h5" --k 2
bad "expected a smaller --k" --cache "$T/short.h5" --checkpoint "$CK" --k 6 --val-fraction 0.5
bad "--val-fraction" --cache "$T/cache.h5" --val-fraction nan
bad "--val-fraction" --cache "$T/cache.h5" --val-fraction 1
bad "--mlp-lr" --cache "$T/cache.h5" --mlp-lr inf
bad "--readouts" --cache "$T/cache.h5" --readouts ridge,lasso
bad "--window" --cache "$T/cache.h5" --checkpoint "$CK" --window 9
bad "training and" --cache "$T/short.h5" --val-fraction 0.9
bad "file not found" --cache "$T/nothere.h5"
bad "expected a larger --stride" --cache "$T/cache.h5" --memory-gb 0.0001
# --out naming an input, by identity: the checkpoint directory (through its `latest` link), or the cache file
for out in "$T/run/checkpoints/latest" "$T/cache.h5"; do
  if "$JWM" probe --cache "$T/cache.h5" --checkpoint "$CK" --out "$out" > /dev/null 2> "$T/err"; then
    fail "--out $out (an input) accepted"
  fi
  [ "$(wc -l < "$T/err")" -eq 1 ] && grep -q -- "--out" "$T/err" || fail "--out $out: $(cat "$T/err")"
done
[ -e "$CK/probe.csv" ] && fail "wrote into the checkpoint"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
