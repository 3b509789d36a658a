#!/usr/bin/env bash
# test_slurm_sweep.sh — slurm/sweep.sbatch under a real single-node Slurm (tests/cli/slurm_cluster.sh) on the two
# epoch checkpoints of a `jwm train --debug` run, each evaluation on 2 tasks with a tiny planning budget:
#  * a job array (--array=0-1) evaluates one checkpoint per task into DIR/<checkpoint name>; per-episode results
#    equal a single-process `jwm eval` of the same checkpoint (episode seeds do not depend on the rank count);
#  * one job without --array evaluates both in turn, with the same results;
#  * two runs' checkpoints/latest (one basename) get two directories, each with its own checkpoint's results;
#  * an array index past the last checkpoint fails with a message naming the count;
#  * an evaluation task preempted with `scontrol requeue` resumes its finished episodes and ends with the same table.
# Exit 77 (ctest: skipped, reason printed) only where the daemons cannot run (not root).
# Usage: bash test_slurm_sweep.sh <path-to-jwm> <source-dir>
set -u
JWM=$(realpath "$1")
SRC=$(realpath "$2")
export JWM
. "$SRC/tests/cli/cli_test_lib.sh" slurm_sweep
source "$SRC/tests/cli/slurm_cluster.sh"
chmod 755 "$T"  # munged needs every directory above its socket to be searchable by all
CLI_CLEANUP=slurm_cluster_stop

. "$SRC/tests/cli/wall_cache.sh"
wall_cache_make "$T" 24 45 1
CFG=$(wall_cpu_config "$T") || exit 1
"$JWM" train --config "$CFG" --set data.cache="$T/cache.h5" --debug --run-dir "$T/run" \
  --quiet > "$T/train.log" 2>&1 || { echo "FAIL: train --debug: $(tail -5 "$T/train.log")"; exit 1; }
CKPTS="$T/run/checkpoints/epoch-*"
[ "$(compgen -G "$CKPTS" | wc -l)" = 2 ] || { echo "FAIL: expected 2 epoch checkpoints: $(ls "$T/run/checkpoints")"; exit 1; }
EVAL=(--env wall --set samples=8 --set elites=2 --set iterations=2 --no-progress)

# per-episode results without the timing columns (plan_seconds, episode_seconds)
results() { cut -d, -f1-4,7- "$1"; }

# Single-process references.
for e in epoch-0001 epoch-0002; do
  "$JWM" eval --checkpoint "$T/run/checkpoints/$e" --out "$T/ref/$e" "${EVAL[@]}" --set episodes=4 > "$T/ref-$e.log" 2>&1 \
    || fail "direct eval of $e: $(tail -3 "$T/ref-$e.log")"
  results "$T/ref/$e/episodes.csv" > "$T/ref-$e.res"
done

slurm_cluster_start "$T/slurm"
rc=$?
[ $rc = 77 ] && exit 77
[ $rc = 0 ] || exit 1

# Job array: one checkpoint per task.
J=$(slurm_submit --chdir="$T" -o "$T/arr-%A_%a.out" --array=0-1 -N 1 -n 2 "$SRC/slurm/sweep.sbatch" \
      --checkpoints "$CKPTS" --out "$T/arr" "${EVAL[@]}" --set episodes=4)
for i in 0 1; do
  st=$(slurm_wait_state "${J}_$i" 600)
  [ "$st" = COMPLETED ] && ok "array task $i completed" || { fail "array task $i ended $st: $(cat "$T/arr-${J}_$i.out")"; slurm_logs; }
done
for e in epoch-0001 epoch-0002; do
  if [ -f "$T/arr/$e/episodes.csv" ] && cmp -s "$T/ref-$e.res" <(results "$T/arr/$e/episodes.csv"); then
    ok "array: $e results equal the single-process evaluation"
  else
    fail "array: $e results differ or are missing: $(ls "$T/arr/$e" 2>&1)"
  fi
done
grep -q "2 task(s)" "$T/arr-${J}_0.out" || fail "array task 0 did not run on 2 tasks: $(head -3 "$T/arr-${J}_0.out")"

# One job, both checkpoints in turn.
J=$(slurm_submit --chdir="$T" -o "$T/one-%j.out" -N 1 -n 2 "$SRC/slurm/sweep.sbatch" --checkpoints "$CKPTS" \
      --out "$T/one" "${EVAL[@]}" --set episodes=4)
st=$(slurm_wait_state "$J" 600)
[ "$st" = COMPLETED ] && ok "one-job sweep completed" || fail "one-job sweep ended $st: $(tail -5 "$T/one-$J.out")"
for e in epoch-0001 epoch-0002; do
  cmp -s "$T/ref-$e.res" <(results "$T/one/$e/episodes.csv" 2> /dev/null) && ok "one job: $e results equal" \
    || fail "one job: $e results differ or are missing"
done

# Two runs' checkpoints/latest share a basename: each gets its own directory, DIR/<path with / as _>, holding its own
# checkpoint's results (before: both went to DIR/latest and the second was "finished earlier", the first's numbers).
"$JWM" train --config "$CFG" --set data.cache="$T/cache.h5" --set training.seed=5 --debug --run-dir "$T/run2" \
  --quiet > "$T/train2.log" 2>&1 || fail "train --debug run2: $(tail -3 "$T/train2.log")"
J=$(slurm_submit --chdir="$T" -o "$T/lat-%j.out" -N 1 -n 2 "$SRC/slurm/sweep.sbatch" \
      --checkpoints "$T/run*/checkpoints/latest" --out "$T/lat" "${EVAL[@]}" --set episodes=2)
st=$(slurm_wait_state "$J" 600)
[ "$st" = COMPLETED ] && ok "sweep of two runs' latest completed" || fail "sweep of two latest ended $st: $(tail -5 "$T/lat-$J.out")"
[ -e "$T/lat/latest" ] && fail "two runs' latest collided in $T/lat/latest"
for r in run run2; do
  k="$T/$r/checkpoints/latest" n="${T#/}/$r/checkpoints/latest"
  n=${n//\//_}
  "$JWM" eval --checkpoint "$k" --out "$T/ref-lat-$r" "${EVAL[@]}" --set episodes=2 > /dev/null 2>&1 || fail "direct eval of $k"
  cmp -s <(results "$T/ref-lat-$r/episodes.csv") <(results "$T/lat/$n/episodes.csv" 2> /dev/null) \
    && ok "two latest: $r's results in lat/$n" || fail "two latest: lat/$n missing or not $r's: $(ls "$T/lat")"
done

# An array index past the last checkpoint fails and says how many there are.
J=$(slurm_submit --chdir="$T" -o "$T/oob-%A_%a.out" --array=2 -N 1 -n 1 "$SRC/slurm/sweep.sbatch" \
      --checkpoints "$CKPTS" --out "$T/oob" "${EVAL[@]}")
st=$(slurm_wait_state "${J}_2" 300)
[ "$st" = FAILED ] && grep -q "has only 2 checkpoints" "$T/oob-${J}_2.out" && ok "array index out of range refused" \
  || fail "array index 2 of 2: state $st: $(cat "$T/oob-${J}_2.out")"

# Preemption of an evaluation task: requeued, it resumes from its finished episodes, same table in the end.
"$JWM" eval --checkpoint "$T/run/checkpoints/epoch-0002" --out "$T/ref40" "${EVAL[@]}" --set episodes=40 \
  > "$T/ref40.log" 2>&1 || fail "direct eval, 40 episodes: $(tail -3 "$T/ref40.log")"
J=$(slurm_submit --chdir="$T" -o "$T/pre-%A_%a.out" --array=1 -N 1 -n 2 "$SRC/slurm/sweep.sbatch" \
      --checkpoints "$CKPTS" --out "$T/pre" "${EVAL[@]}" --set episodes=40)
done_eps=0
for i in $(seq 600); do
  done_eps=$(cat "$T"/pre/epoch-0002/episodes.r*.jsonl 2> /dev/null | wc -l)
  [ "$done_eps" -ge 4 ] && break
  sleep 0.2
done
if [ -f "$T/pre/epoch-0002/eval.csv" ]; then
  fail "evaluation finished before it could be preempted (raise the episode count)"
else
  echo "requeueing array task ${J}_1 after $done_eps finished episodes"
  scontrol requeue "${J}_1"
  st=$(slurm_wait_state "${J}_1" 120 PENDING)
  [ "$st" = PENDING ] || fail "requeued eval task is $st, expected PENDING"
  # the records written before the preemption, timings included (a recomputed episode would time differently)
  for f in "$T"/pre/epoch-0002/episodes.r*.jsonl; do grep -a '}$' "$f"; done | sort > "$T/pre_before"
  slurm_release_requeued "${J}_1"
  st=$(slurm_wait_state "${J}_1" 900)
  [ "$st" = COMPLETED ] && [ "$(slurm_job_field "${J}_1" Restarts)" = 1 ] && ok "preempted eval task requeued and completed" \
    || fail "preempted eval task: $st, Restarts=$(slurm_job_field "${J}_1" Restarts): $(tail -5 "$T/pre-${J}_1.out")"
  for f in "$T"/pre/epoch-0002/episodes.r*.jsonl; do grep -a '}$' "$f"; done | sort > "$T/pre_after"
  if [ -s "$T/pre_before" ] && [ -z "$(comm -23 "$T/pre_before" "$T/pre_after")" ]; then
    ok "requeued evaluation kept its $(wc -l < "$T/pre_before") episodes finished before the preemption (resumed)"
  else
    fail "requeued evaluation did not resume: records before the preemption missing afterwards"
  fi
  cmp -s <(results "$T/ref40/episodes.csv") <(results "$T/pre/epoch-0002/episodes.csv" 2> /dev/null) \
    && ok "preempted + resumed evaluation equals the uninterrupted one (40 episodes)" \
    || fail "preempted + resumed evaluation differs: $(diff <(results "$T/ref40/episodes.csv") <(results "$T/pre/epoch-0002/episodes.csv" 2>&1) | head -4)"
fi

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
