#!/usr/bin/env bash
# test_slurm_study.sh — slurm/study.sbatch under a real single-node Slurm (tests/cli/slurm_cluster.sh) on the tiny
# study (tests/cli/study_tiny.sh, 4 cells of 1 rank):
#  * `jwm study --count` sizes the array; a job array (--array=0-3, one cell per task, trainings and evaluations
#    launched with srun) ends with the same study.csv, byte for byte, as a local `jwm study` under mpirun, written
#    by whichever task finished the last cell;
#  * a task requeued with `scontrol requeue` once its training has started runs again (Restarts = 1), skipping or
#    resuming what it had done, and the table is still the local one;
#  * outside Slurm, and with --cell given, the script refuses with one line.
# Exit 77 (ctest: skipped, reason printed) only where the daemons cannot run (not root).
# Usage: bash test_slurm_study.sh <path-to-jwm> <source-dir>
set -u
JWM=$(realpath "$1")
SRC=$(realpath "$2")
export JWM
. "$SRC/tests/cli/cli_test_lib.sh" slurm_study
need_mpirun
source "$SRC/tests/cli/slurm_cluster.sh"
chmod 755 "$T"  # munged needs every directory above its socket to be searchable by all
CLI_CLEANUP=slurm_cluster_stop
. "$SRC/tests/cli/study_tiny.sh"
SPEC=$(study_tiny_spec "$T") || { echo "$SPEC"; exit 1; }

# outside Slurm: refused
bash "$SRC/slurm/study.sbatch" --spec "$SPEC" --out "$T/x" > /dev/null 2> "$T/err.txt" && fail "study.sbatch ran outside Slurm"
[ "$(wc -l < "$T/err.txt")" = 1 ] && grep -q "not running under Slurm" "$T/err.txt" || fail "outside Slurm: $(cat "$T/err.txt")"

# the local reference
"$JWM" study --spec "$SPEC" --out "$T/ref" --launcher "mpirun --oversubscribe -np {ranks}" > /dev/null 2> "$T/ref.log" \
  || { echo "FAIL: local study: $(tail -3 "$T/ref.log")"; exit 1; }
n=$("$JWM" study --spec "$SPEC" --count)
[ "$n" = 4 ] || fail "--count: $n, expected 4"

slurm_cluster_start "$T/slurm"
rc=$?
[ $rc = 77 ] && exit 77
[ $rc = 0 ] || exit 1

J=$(slurm_submit --chdir="$T" -o "$T/arr-%A_%a.out" --array=0-$((n - 1)) -N 1 -n 1 "$SRC/slurm/study.sbatch" \
      --spec "$SPEC" --out "$T/arr")
# requeue task 3 once its training has started (or, on a fast machine, after it finished: it must then redo nothing)
for _ in $(seq 1 1200); do
  grep -q "study: cell 3 .*: training" "$T/arr-${J}_3.out" 2> /dev/null && break
  sleep 0.1
done
echo "requeueing array task ${J}_3: $(grep 'study: cell 3' "$T/arr-${J}_3.out" 2> /dev/null | tail -1)"
scontrol requeue "${J}_3"
st=$(slurm_wait_state "${J}_3" 120 PENDING)
[ "$st" = PENDING ] || fail "requeued study task is $st, expected PENDING"
slurm_release_requeued "${J}_3"
for i in $(seq 0 $((n - 1))); do
  st=$(slurm_wait_state "${J}_$i" 600)
  [ "$st" = COMPLETED ] && ok "array task $i completed" || { fail "array task $i ended $st: $(tail -5 "$T/arr-${J}_$i.out")"; slurm_logs; }
done
[ "$(slurm_job_field "${J}_3" Restarts)" = 1 ] && ok "task 3 was requeued and ran again" \
  || fail "task 3: Restarts=$(slurm_job_field "${J}_3" Restarts)"
grep -q "on 1 node(s) x 1 task(s)" "$T/arr-${J}_0.out" || fail "array task 0: $(head -2 "$T/arr-${J}_0.out")"
grep -q "srun --mpi" "$T"/arr/logs/cell-0000.train.log || fail "cell 0 was not trained through srun: $(head -1 "$T"/arr/logs/cell-0000.train.log)"
# the last task to finish wrote the table: the local one, byte for byte (rerun the aggregation nowhere)
if cmp -s "$T/ref/study.csv" "$T/arr/study.csv"; then
  ok "array: study.csv byte-identical to the local study's"
else
  fail "array: study.csv differs or is missing: $(diff "$T/ref/study.csv" "$T/arr/study.csv" 2>&1 | head -5)"
fi
cmp -s "$T/ref/findings.md" "$T/arr/findings.md" || fail "array: findings.md differs"
[ "$(compgen -G "$T/arr/runs/*/checkpoints/epoch-0002" | wc -l)" = 4 ] || fail "array: expected 4 trained runs"

# --cell is the script's to set
J=$(slurm_submit --chdir="$T" -o "$T/bad-%j.out" -N 1 -n 1 "$SRC/slurm/study.sbatch" --spec "$SPEC" --out "$T/arr" --cell 1)
st=$(slurm_wait_state "$J" 120)
[ "$st" = FAILED ] && grep -q "the script sets --cell" "$T/bad-$J.out" && ok "--cell refused" \
  || fail "--cell given: $st: $(cat "$T/bad-$J.out")"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
