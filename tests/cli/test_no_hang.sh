#!/usr/bin/env bash
# test_no_hang.sh — no hang on any path (issue 21 class 4): a FIFO in place of each file jwm reads (and of the logs
# it appends to) is a one-line error naming it, never a process blocked in open(). Every reader goes through
# base/file_identity's checked open (O_NONBLOCK + fstat on the descriptor). The FIFOs have no writer, so a reader
# that opens one the ordinary way waits forever: `timeout` turns that into a failure of this test.
# Usage: bash test_no_hang.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" no_hang
need_mpirun
. "$SRC/tests/cli/wall_cache.sh"
wall_stopped_run "$T"  # $T/run, latest -> step-00000004
EVAL=(--env wall --set episodes=1 --set samples=8 --set elites=2 --set iterations=1 --no-progress)

# no_hang <name> <setup> <cmd...>: in a fresh copy $R of the run ($C: its latest checkpoint), <setup> puts a FIFO
# somewhere; the command must end within 60 s with exit 1 and one stderr line (under mpirun: the same line from every
# rank) that says the path is not a regular file.
no_hang() {
  local name=$1 setup=$2; shift 2
  R="$T/$name"; rm -rf "$R"; cp -a "$T/run" "$R"
  C="$R/checkpoints/step-00000004"
  eval "$setup"
  local args=() a
  for a in "$@"; do args+=("$(eval printf %s "\"$a\"")"); done
  timeout 60 "${args[@]}" > /dev/null 2> "$T/err"
  local rc=$?
  if [ $rc = 124 ] || [ $rc = 137 ]; then fail "$name: hung (killed after 60 s): ${args[*]}"; return; fi
  [ $rc = 1 ] || { fail "$name: exit $rc (expected 1): $(head -3 "$T/err")"; return; }
  # under mpirun: one line per rank, the same on each (mpirun adds its own banner)
  [ "${args[0]}" = mpirun ] && { grep '^jwm: error' "$T/err" | sort -u > "$T/err.u"; mv "$T/err.u" "$T/err"; }
  [ "$(grep -c . "$T/err")" = 1 ] || fail "$name: expected one error line, got: $(cat "$T/err")"
  grep -q "FIFO\|regular file" "$T/err" && ok "$name: $(cut -c1-170 "$T/err")" || fail "$name: error does not say what is wrong: $(cat "$T/err")"
}
fifo() { rm -f "$1" && mkfifo "$1"; }

# the checkpoint's files, read by eval, sweep, rollout and --resume
no_hang ck_checksums 'fifo "$C/checksums.json"' '$JWM' eval --checkpoint '$C' "${EVAL[@]}" --out '$R/o'
no_hang ck_model_eval 'fifo "$C/model.safetensors"' '$JWM' eval --checkpoint '$C' "${EVAL[@]}" --out '$R/o'
no_hang ck_model_sweep 'fifo "$C/model.safetensors"' '$JWM' sweep --checkpoints '$C' --set episodes=1 --set env=wall --out '$R/o'
no_hang ck_model_json 'fifo "$C/model.json"' '$JWM' rollout --checkpoint '$C' --inputs '$T/cache.h5' --out '$R/p.h5'
no_hang ck_norm_stats 'fifo "$C/norm_stats.json"' '$JWM' eval --checkpoint '$C' "${EVAL[@]}" --out '$R/o'
no_hang ck_trainer_state 'fifo "$C/trainer_state.json"' '$JWM' train --run-dir '$R' --resume --quiet
no_hang ck_optim 'fifo "$C/optim.safetensors"' '$JWM' train --run-dir '$R' --resume --quiet
# the run directory's files, read or appended to by --resume
no_hang run_config 'fifo "$R/config.json"' '$JWM' train --run-dir '$R' --resume --quiet
no_hang run_config_given 'fifo "$R/config.json"' '$JWM' train --config '$CFG' "${SMALL[@]}" --run-dir '$R' --resume --quiet
no_hang run_train_jsonl 'fifo "$R/train.jsonl"' '$JWM' train --run-dir '$R' --resume --quiet
no_hang run_norm_stats 'fifo "$R/norm_stats.json"' '$JWM' train --run-dir '$R' --resume --quiet
no_hang run_epochs_csv 'fifo "$R/epochs.csv"' '$JWM' train --run-dir '$R' --resume --quiet
no_hang run_eval_config 'mkdir -p "$R/eval"; fifo "$R/eval/config.json"' \
  mpirun --oversubscribe -n 2 '$JWM' train --run-dir '$R' --resume --eval-ranks 1 --quiet
# inputs named on the command line or in a config
no_hang config 'fifo "$R/c.yaml"' '$JWM' train --config '$R/c.yaml' --run-dir '$R/new' --quiet
no_hang goal_dataset 'fifo "$R/goals.h5"' '$JWM' eval --checkpoint '$C' "${EVAL[@]}" --set 'goal_dataset=$R/goals.h5' --out '$R/o'
no_hang oracle_stats 'fifo "$R/stats.json"' '$JWM' eval --oracle "${EVAL[@]}" --stats '$R/stats.json' --out '$R/o'
# an evaluation directory being resumed
no_hang out_eval_config 'mkdir -p "$R/o"; fifo "$R/o/eval_config.json"' '$JWM' eval --checkpoint '$C' "${EVAL[@]}" --out '$R/o'
no_hang out_records '"$JWM" eval --checkpoint "$C" "${EVAL[@]}" --out "$R/o" > /dev/null 2>&1; fifo "$R/o/episodes.r0000.jsonl"' \
  '$JWM' eval --checkpoint '$C' "${EVAL[@]}" --out '$R/o'

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
