#!/usr/bin/env bash
# test_slurm_train.sh — slurm/train.sbatch under a real single-node Slurm (tests/cli/slurm_cluster.sh), 1 node x 2
# tasks on a small Wall cache:
#  * preemption: `scontrol requeue` mid-run → Slurm SIGTERMs the job, the trainer checkpoints and exits 0, Slurm
#    requeues it, the script resumes it (--resume), and the whole loss trajectory and the final parameters equal
#    an uninterrupted `mpirun -n 2 jwm train` bit for bit;
#  * time limit: SIGUSR1 to the batch script (what --signal=B:USR1@300 delivers) → forwarded to the tasks, the
#    trainer checkpoints, the script requeues its own job, which resumes — again bit-identical;
#  * a run directory that already holds a checkpoint is continued, not refused (the script adds --resume);
#  * a trainer that fails after SIGUSR1 ends the job FAILED, not requeued (a stand-in trainer that exits 3);
#  * a dangling checkpoints/latest fails the job with the trainer's one line, the run directory unchanged.
# Exit 77 (ctest: skipped, reason printed) only where the daemons cannot run (not root).
# Usage: bash test_slurm_train.sh <path-to-jwm> <source-dir>
set -u
JWM=$(realpath "$1")
SRC=$(realpath "$2")
export JWM
. "$SRC/tests/cli/cli_test_lib.sh" slurm_train
source "$SRC/tests/cli/slurm_cluster.sh"
chmod 755 "$T"  # munged needs every directory above its socket to be searchable by all
CLI_CLEANUP=slurm_cluster_stop

. "$SRC/tests/cli/wall_cache.sh"
wall_cache_make "$T" 24 45 1
CFG=$(wall_cpu_config "$T") || exit 1
[ -f "$CFG" ] || { echo "FAIL: $CFG missing"; exit 1; }
EPOCHS=9 ITERS=10  # 90 steps, long enough to be stopped mid-run (and most likely mid-epoch: a step-N checkpoint)
RUN=(--config "$CFG" --set data.cache="$T/cache.h5" --set predictor.depth=2 --set optimization.epochs=$EPOCHS
     --set optimization.iterations_per_epoch=$ITERS --set optimization.global_batch=4 --set training.val_every=0)
final=$(printf 'epoch-%04d' $EPOCHS)

# losses of train.jsonl, one line per step (exact decimal text of the doubles)
losses() { $PY -c 'import json,sys; [print(json.loads(l)["step"], repr(json.loads(l)["loss"])) for l in open(sys.argv[1])]' "$1"; }

# The uninterrupted reference: the same 2 ranks under mpirun, outside Slurm.
mpirun --oversubscribe -n 2 "$JWM" train "${RUN[@]}" --run-dir "$T/ref" --quiet > "$T/ref.log" 2>&1 \
  || { echo "FAIL: reference run: $(tail -5 "$T/ref.log")"; exit 1; }
losses "$T/ref/train.jsonl" > "$T/ref.loss"
[ "$(wc -l < "$T/ref.loss")" = $((EPOCHS * ITERS)) ] || fail "reference: $(wc -l < "$T/ref.loss") steps, expected $((EPOCHS * ITERS))"

slurm_cluster_start "$T/slurm"
rc=$?
[ $rc = 77 ] && exit 77
[ $rc = 0 ] || exit 1

# wait_checkpoint RUN_DIR JOB: until RUN_DIR has a checkpoint (latest) and the job still runs; 0 if so.
wait_checkpoint() {
  local i
  for i in $(seq 600); do
    [ -e "$1/checkpoints/$final" ] && return 1  # finished: too late to preempt
    [ -e "$1/checkpoints/latest" ] && [ "$(slurm_job_field "$2" JobState)" = RUNNING ] && return 0
    sleep 0.2
  done
  return 1
}

# check_resumed NAME JOB RUN_DIR LOG: the job ran twice, the second run resumed, the result equals the reference.
check_resumed() {
  local name=$1 job=$2 run=$3 log=$4 st restarts
  st=$(slurm_wait_state "$job" 120 PENDING)
  [ "$st" = PENDING ] || fail "$name: job $job is $st after the stop, expected PENDING (requeued)"
  slurm_release_requeued "$job"
  st=$(slurm_wait_state "$job" 900)
  restarts=$(slurm_job_field "$job" Restarts)
  if [ "$st" = COMPLETED ] && [ "$restarts" = 1 ]; then
    ok "$name: job $job requeued and completed (Restarts=1)"
  else
    fail "$name: job $job ended $st with Restarts=$restarts: $(tail -5 "$log")"; slurm_logs
  fi
  grep -q "stopped after" "$log" && echo "$name: $(tr '\r' '\n' < "$log" | grep -a -m1 '^stopped after')" \
    || fail "$name: the first run did not stop cleanly at a checkpoint: $(grep -a -v ETA "$log" | tail -5)"
  grep "restart 1" "$log" | grep -q -- "--resume" || fail "$name: the second run was not started with --resume"
  losses "$run/train.jsonl" > "$run.loss"
  cmp -s "$T/ref.loss" "$run.loss" && ok "$name: loss trajectory bit-identical to the uninterrupted run ($(wc -l < "$run.loss") steps)" \
    || fail "$name: losses differ from the uninterrupted run: $(diff "$T/ref.loss" "$run.loss" | head -4)"
  cmp -s "$T/ref/checkpoints/$final/model.safetensors" "$run/checkpoints/$final/model.safetensors" \
    && ok "$name: final parameters identical" || fail "$name: final parameters differ"
}

# Preemption: scontrol requeue (SIGTERM to every process of the job, KillWait 30 s, requeue).
J=$(slurm_submit --chdir="$T" -o "$T/pre-%j.out" -N 1 -n 2 "$SRC/slurm/train.sbatch" "${RUN[@]}" --run-dir "$T/pre")
if wait_checkpoint "$T/pre" "$J"; then
  echo "requeueing job $J after $(readlink "$T/pre/checkpoints/latest")"
  scontrol requeue "$J"
  check_resumed "scontrol requeue" "$J" "$T/pre" "$T/pre-$J.out"
  grep -q "SIGTERM" "$T/pre-$J.out" || fail "scontrol requeue: the script did not see SIGTERM"
else
  fail "scontrol requeue: job $J never ran with a checkpoint to preempt ($(slurm_job_field "$J" JobState)): $(tail -5 "$T/pre-$J.out")"
fi

# Time limit: SIGUSR1 to the batch shell, as --signal=B:USR1@300 delivers it.
J=$(slurm_submit --chdir="$T" -o "$T/usr1-%j.out" -N 1 -n 2 "$SRC/slurm/train.sbatch" "${RUN[@]}" --run-dir "$T/usr1")
if wait_checkpoint "$T/usr1" "$J"; then
  echo "signalling job $J (batch script) with USR1 after $(readlink "$T/usr1/checkpoints/latest")"
  scancel --batch --signal=USR1 "$J"
  check_resumed "SIGUSR1 before the time limit" "$J" "$T/usr1" "$T/usr1-$J.out"
  grep -q "requeueing job $J" "$T/usr1-$J.out" || fail "SIGUSR1: the script did not requeue itself"
else
  fail "SIGUSR1: job $J never ran with a checkpoint to signal: $(tail -5 "$T/usr1-$J.out")"
fi

# A trainer that fails after SIGUSR1 (its checkpoint write failed, say): the job ends FAILED and is not requeued.
# A stand-in for jwm that exits 3 on the signal keeps this case independent of any real failure mode.
printf '%s\n' '#!/usr/bin/env bash' 'trap '"'"'echo "failing trainer: SIGUSR1: exit 3"; exit 3'"'"' USR1' \
  'touch "$FAIL_READY.$SLURM_PROCID"' 'while :; do sleep 0.1; done' > "$T/failing_jwm"
chmod 755 "$T/failing_jwm"
J=$(JWM="$T/failing_jwm" FAIL_READY="$T/failing.ready" slurm_submit --chdir="$T" -o "$T/fail-%j.out" -N 1 -n 2 \
      "$SRC/slurm/train.sbatch" --run-dir "$T/fail")
for i in $(seq 300); do [ -e "$T/failing.ready.0" ] && [ -e "$T/failing.ready.1" ] && break; sleep 0.2; done
scancel --batch --signal=USR1 "$J"
st=$(slurm_wait_state "$J" 120)
restarts=$(slurm_job_field "$J" Restarts)
[ "$st" = FAILED ] && [ "$restarts" = 0 ] && ! grep -q "requeueing job" "$T/fail-$J.out" \
  && ok "a trainer failing after SIGUSR1: job FAILED, not requeued" \
  || { fail "a trainer failing after SIGUSR1: job $st, Restarts=$restarts: $(tail -4 "$T/fail-$J.out")"; slurm_logs; }

# A dangling checkpoints/latest (its checkpoint deleted): the job fails with the trainer's one line and the run
# directory is left as it was (before: no --resume was added and a fresh run started over, replacing its logs).
cp -a "$T/ref" "$T/dangle"
rm -rf "$T/dangle/checkpoints/$final"
before=$(cd "$T/dangle" && find . -type f | sort | xargs md5sum)
J=$(slurm_submit --chdir="$T" -o "$T/dangle-%j.out" -N 1 -n 2 "$SRC/slurm/train.sbatch" "${RUN[@]}" --run-dir "$T/dangle")
st=$(slurm_wait_state "$J" 300)
[ "$st" = FAILED ] && grep -q "checkpoints/latest -> $final: the checkpoint it points at does not exist" "$T/dangle-$J.out" \
  && ok "dangling latest: job FAILED with the trainer's refusal" || fail "dangling latest: job $st: $(tail -4 "$T/dangle-$J.out")"
[ "$before" = "$(cd "$T/dangle" && find . -type f | sort | xargs md5sum)" ] || fail "dangling latest: the run directory changed"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
