#!/usr/bin/env bash
# test_slurm.sh — slurm/gen-data.sbatch and slurm/cache.sbatch under a real single-node Slurm (tests/cli/slurm_cluster.sh:
# munged + slurmctld + slurmd from Debian, temporary directories, stopped by pid at the end): every script refuses to
# run outside Slurm; 2-task jobs give files byte-identical to single-process runs; a cache job preempted with
# `scontrol requeue` mid-run is requeued by Slurm, resumes from its finished episodes and gives the same file.
# Exit 77 (ctest: skipped, with the reason printed) only where the daemons cannot run (not root).
# Usage: bash test_slurm.sh <path-to-jwm> <source-dir>
set -u
JWM=$(realpath "$1")
SRC=$(realpath "$2")
export JWM
. "$SRC/tests/cli/cli_test_lib.sh" slurm
source "$SRC/tests/cli/slurm_cluster.sh"
chmod 755 "$T"  # munged needs every directory above its socket to be searchable by all
CLI_CLEANUP=slurm_cluster_stop

# Outside Slurm every script refuses, with one clear line and a non-zero status.
for s in gen-data cache train sweep; do
  if env -u SLURM_JOB_ID bash "$SRC/slurm/$s.sbatch" --config x > "$T/o" 2> "$T/e"; then
    fail "$s.sbatch ran outside Slurm"
  elif [ "$(wc -l < "$T/e")" = 1 ] && grep -q "not running under Slurm" "$T/e" && grep -q "sbatch" "$T/e"; then
    ok "$s.sbatch refuses outside Slurm"
  else
    fail "$s.sbatch outside Slurm: expected one line naming Slurm and sbatch, got: $(cat "$T/e")"
  fi
done

slurm_cluster_start "$T/slurm"
rc=$?
[ $rc = 77 ] && exit 77
[ $rc = 0 ] || exit 1

# gen-data on 2 tasks = a single-process run, byte for byte.
GEN=(--env wall --episodes 6 --steps 10 --no-progress)
J=$(slurm_submit --chdir="$T" -o "$T/gen-%j.out" -N 1 -n 2 "$SRC/slurm/gen-data.sbatch" "${GEN[@]}" --out "$T/wall.h5")
st=$(slurm_wait_state "$J" 600)
if [ "$st" = COMPLETED ]; then
  grep -q "1 node(s) x 2 task(s)" "$T/gen-$J.out" && ok "gen-data job $J ran on 2 tasks" || fail "gen-data job log: $(cat "$T/gen-$J.out")"
else
  fail "gen-data job $J ended $st: $(cat "$T/gen-$J.out")"; slurm_logs
fi
"$JWM" gen-data "${GEN[@]}" --out "$T/wall_direct.h5" 2> "$T/gd.err" || fail "direct gen-data: $(cat "$T/gd.err")"
cmp -s "$T/wall.h5" "$T/wall_direct.h5" && ok "gen-data under Slurm (2 tasks) is byte-identical to 1 process" \
  || fail "gen-data under Slurm differs from the direct run"

# cache on 2 tasks = a single-process run, byte for byte.
J=$(slurm_submit --chdir="$T" -o "$T/cache-%j.out" -N 1 -n 2 "$SRC/slurm/cache.sbatch" --data "$T/wall.h5" \
      --out "$T/cache.h5" --quiet)
st=$(slurm_wait_state "$J" 600)
[ "$st" = COMPLETED ] && ok "cache job $J completed" || { fail "cache job $J ended $st: $(cat "$T/cache-$J.out")"; slurm_logs; }
"$JWM" cache --data "$T/wall.h5" --out "$T/cache_direct.h5" --quiet 2> "$T/c.err" || fail "direct cache: $(cat "$T/c.err")"
cmp -s "$T/cache.h5" "$T/cache_direct.h5" && ok "cache under Slurm (2 tasks) is byte-identical to 1 process" \
  || fail "cache under Slurm differs from the direct run"

# Preemption: a larger cache job requeued (scontrol requeue) after its first finished episodes resumes from them.
"$JWM" gen-data --env wall --episodes 200 --steps 100 --no-progress --out "$T/big.h5" 2> "$T/gd2.err" \
  || fail "gen-data big: $(cat "$T/gd2.err")"
"$JWM" cache --data "$T/big.h5" --out "$T/big_direct.h5" --quiet 2> "$T/c2.err" || fail "direct cache big: $(cat "$T/c2.err")"
J=$(slurm_submit --chdir="$T" -o "$T/pre-%j.out" -N 1 -n 2 "$SRC/slurm/cache.sbatch" --data "$T/big.h5" \
      --out "$T/big.h5.cache")
parts=0
for i in $(seq 600); do
  parts=$(ls "$T/big.h5.cache.parts" 2> /dev/null | grep -c '^ep_.*\.h5$')
  [ "$parts" -ge 10 ] && break
  [ "$(slurm_job_field "$J" JobState)" = COMPLETED ] && break
  sleep 0.5
done
if [ -e "$T/big.h5.cache" ]; then
  fail "cache job finished before it could be preempted (make the dataset larger)"
else
  scontrol requeue "$J" && echo "requeued job $J after $parts finished episodes"
  st=$(slurm_wait_state "$J" 120 PENDING)
  [ "$st" = PENDING ] || fail "requeued job $J is $st, expected PENDING"
  slurm_release_requeued "$J"
  st=$(slurm_wait_state "$J" 900)
  restarts=$(slurm_job_field "$J" Restarts)
  if [ "$st" = COMPLETED ] && [ "$restarts" = 1 ]; then
    ok "preempted cache job $J requeued and completed (Restarts=$restarts)"
  else
    fail "preempted cache job $J: state $st, Restarts=$restarts: $(tail -5 "$T/pre-$J.out")"; slurm_logs
  fi
  grep -q "restart 1" "$T/pre-$J.out" || fail "no second run (restart 1) in the job log"
  grep -Eq "resuming: [1-9][0-9]* of 200" "$T/pre-$J.out" && ok "requeued run resumed: $(grep -o 'resuming: [0-9]* of 200' "$T/pre-$J.out")" \
    || fail "requeued run did not resume from finished episodes: $(grep -a -v ETA "$T/pre-$J.out" | tail -5)"
  cmp -s "$T/big.h5.cache" "$T/big_direct.h5" && ok "preempted + resumed cache is byte-identical to the direct run" \
    || fail "preempted + resumed cache differs from the direct run"
fi

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
