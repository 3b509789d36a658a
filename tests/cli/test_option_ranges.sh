#!/usr/bin/env bash
# test_option_ranges.sh — every numeric option of every command is range-checked: out-of-range, beyond
# int64, non-integer for an integer, and non-finite values are one-line errors with a non-zero exit (never
# clamped, never "the default", never a segfault); model-info's size arithmetic cannot overflow.
# Usage: bash test_option_ranges.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" options
printf '0.1,0\n' > "$T/a.csv"
CFG=$(ls "$SRC"/configs/predictor/*.yaml | head -1)
"$JWM" gen-data --env wall --episodes 2 --steps 8 --out "$T/w.h5" --no-progress 2> /dev/null || fail "gen-data"

# bad <option-name> <value> <command...>: the command given "<option> <value>" must fail with one error line
# naming the option, exit non-zero (not a signal), and write nothing at $T/out*.
bad() {
  local opt=$1 val=$2; shift 2
  rm -rf "$T"/out*
  timeout 60 "$@" "$opt" "$val" > /dev/null 2> "$T/err"
  local rc=$?
  if [ $rc = 0 ]; then fail "$* $opt $val: exited 0"; return; fi
  [ $rc -ge 124 ] && fail "$* $opt $val: exit $rc (crash or hang)"
  [ "$(wc -l < "$T/err")" = 1 ] || fail "$* $opt $val: expected one error line, got: $(cat "$T/err")"
  grep -q -- "$opt" "$T/err" || fail "$* $opt $val: error does not name $opt: $(cat "$T/err")"
  ls "$T"/out* > /dev/null 2>&1 && fail "$* $opt $val: left output $(ls "$T"/out*)"
}
for v in 0 -1 1e3 2147483648 99999999999999999999; do
  bad --batch "$v" "$JWM" bench loader --batches 1 --tokens 4 --width 8 --episodes 2 --episode-len 12
  bad --frames "$v" "$JWM" bench loader --batches 1 --tokens 4 --width 8 --episodes 2 --episode-len 12
done
bad --iters 0 "$JWM" bench predictor --case cpu --no-pytorch
bad --iters -3 "$JWM" bench predictor --case cpu --no-pytorch
bad --steps 0 "$JWM" bench envs
bad --step-ms nan "$JWM" bench loader --batches 1
for v in 99999999999999999999 0 -2 1.5; do
  bad --episodes "$v" "$JWM" gen-data --env wall --out "$T/out.h5" --no-progress
done
for v in -1 1e23 18446744073709551616; do
  bad --seed "$v" "$JWM" gen-data --env wall --episodes 1 --out "$T/out.h5" --no-progress
done
for v in 1e300 nan inf -0.5; do
  bad --noise "$v" "$JWM" gen-data --env pusht --episodes 1 --out "$T/out.h5" --no-progress
done
bad --render-size -5 "$JWM" gen-data --env wall --episodes 1 --out "$T/out.h5" --no-progress
bad --steps 1 "$JWM" gen-data --env wall --episodes 1 --out "$T/out.h5" --no-progress
bad --seed -5 "$JWM" env-replay --env wall --actions "$T/a.csv" --out "$T/out.csv"
bad --render-size 0 "$JWM" env-replay --env wall --seed 1 --actions "$T/a.csv" --out "$T/out.csv"
bad --resolution -5 "$JWM" cache --data "$T/w.h5" --out "$T/out.h5" --quiet
bad --compress 10 "$JWM" cache --data "$T/w.h5" --out "$T/out.h5" --quiet
bad --batch 0 "$JWM" cache --data "$T/w.h5" --out "$T/out.h5" --quiet
bad --batch 2147483647 "$JWM" cache --data "$T/w.h5" --out "$T/out.h5" --quiet
bad --fps nan "$JWM" import-droid --in "$T" --out "$T/out.h5" --quiet
bad --size -1 "$JWM" import-droid --in "$T" --out "$T/out.h5" --quiet
for v in 9223372036854775807 0 -1; do
  bad --batch "$v" "$JWM" model-info --config "$CFG"
  bad --candidates "$v" "$JWM" model-info --config "$CFG"
done
# Commands that came with the trainer and the planners.
for v in -2 1e3 99999999999999999999; do
  bad --stop-after-steps "$v" "$JWM" train --config "$SRC/configs/train/wall_cpu.yaml" --run-dir "$T/out_run"
done
bad --stop-after 0 "$JWM" eval --oracle --env wall --out "$T/out_eval"
bad --window 0 "$JWM" rollout --checkpoint "$T" --inputs "$T/w.h5" --out "$T/out.h5"
bad --episodes 0 "$JWM" action-score --checkpoint "$T" --data "$T/w.h5" --out "$T/out_as"
bad --seed -1 "$JWM" action-score --checkpoint "$T" --data "$T/w.h5" --out "$T/out_as"
for o in --paper-candidates --cpu-candidates --horizon --window --samples --iterations; do
  bad "$o" 0 "$JWM" bench planner --no-pytorch
done
bad --iters 0 "$JWM" bench train
bad --batch 99999999999 "$JWM" bench train
bad --plan-candidates 0 "$JWM" bench predictor --case plan --no-pytorch
bad --plan-chunk -1 "$JWM" bench predictor --case plan --no-pytorch
for o in "--stride 0" "--val-fraction inf" "--val-fraction 1.5" "--seed -1" "--memory-gb 0" "--mlp-hidden 0" \
         "--mlp-epochs 0" "--mlp-lr nan" "--mlp-wd -1" "--mlp-seed 1e23"; do
  bad ${o% *} ${o#* } "$JWM" probe --cache "$T/w.h5" --out "$T/out_probe"
done
for v in 0 7; do bad --k "$v" "$JWM" probe --cache "$T/w.h5" --checkpoint "$T" --out "$T/out_probe"; done
# Config values given with --set: out of range, beyond int64 or non-finite is one line naming the key.
badset() {  # badset <key> <command...> (the command already carries the bad --set)
  local key=$1; shift
  rm -rf "$T"/out*
  timeout 60 "$@" > /dev/null 2> "$T/err"
  local rc=$?
  if [ $rc = 0 ]; then fail "$*: exited 0"; return; fi
  [ $rc -ge 124 ] && fail "$*: exit $rc (crash or hang)"
  [ "$(wc -l < "$T/err")" = 1 ] || fail "$*: expected one error line, got: $(cat "$T/err")"
  grep -q -- "$key" "$T/err" || fail "$*: error does not name $key: $(cat "$T/err")"
  ls "$T"/out*/*.csv > /dev/null 2>&1 && fail "$*: wrote results"
}
for v in 0 99999999999 99999999999999999999 1.5; do
  badset episodes "$JWM" eval --oracle --env wall --out "$T/out_eval" --set episodes=$v
done
badset samples "$JWM" eval --oracle --env wall --out "$T/out_eval" --set samples=4294967296
badset alpha "$JWM" eval --oracle --env wall --out "$T/out_eval" --set alpha=.nan
badset memory_mb "$JWM" eval --oracle --env wall --out "$T/out_eval" --set memory_mb=1e300
for kv in optimization.global_batch=1099511627776 optimization.epochs=0 optimization.lr=.inf \
          optimization.global_batch=99999999999999999999 data.seed=-1 training.reduce_progress=threads; do
  badset "${kv%%=*}" "$JWM" train --config "$SRC/configs/train/wall_cpu.yaml" --run-dir "$T/out_run" --set "$kv"
done

# In range still works, and model-info at the largest accepted sizes prints no negative number.
"$JWM" model-info --config "$CFG" --batch 1048576 --candidates 1048576 > "$T/mi.txt" 2> "$T/mi.err" \
  || fail "model-info at the range limits: $(cat "$T/mi.err")"
grep -q -- " -[0-9]" "$T/mi.txt" && fail "model-info printed a negative size: $(grep -- ' -[0-9]' "$T/mi.txt" | head -2)"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
