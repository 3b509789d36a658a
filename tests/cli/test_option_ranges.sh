#!/usr/bin/env bash
# test_option_ranges.sh — every numeric option of every command is range-checked: out-of-range, beyond
# int64, non-integer for an integer, and non-finite values are one-line errors with a non-zero exit (never
# clamped, never "the default", never a segfault); model-info's size arithmetic cannot overflow.
# Usage: bash test_option_ranges.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
export OMP_NUM_THREADS=1
T=$(mktemp -d /tmp/jwm_test_options.XXXXXX)
trap 'rm -rf "$T"' EXIT
fails=0
fail() { echo "FAIL: $*"; fails=$((fails + 1)); }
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
# In range still works, and model-info at the largest accepted sizes prints no negative number.
"$JWM" model-info --config "$CFG" --batch 1048576 --candidates 1048576 > "$T/mi.txt" 2> "$T/mi.err" \
  || fail "model-info at the range limits: $(cat "$T/mi.err")"
grep -q -- " -[0-9]" "$T/mi.txt" && fail "model-info printed a negative size: $(grep -- ' -[0-9]' "$T/mi.txt" | head -2)"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
