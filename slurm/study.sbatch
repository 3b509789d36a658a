#!/usr/bin/env bash
# study.sbatch — `jwm study` (docs/studies.md): one cell (one training and its evaluations) per job-array task, or
# every cell in turn in one job; each cell's `jwm train` and `jwm eval` run with srun over the job's tasks.
#
#   n=$(jwm study --spec S --count)
#   sbatch --array=0-$((n - 1)) slurm/study.sbatch --spec S --out DIR      # one cell per array task
#   sbatch slurm/study.sbatch --spec S --out DIR                           # every cell, in turn
#
# Array task i runs `jwm study --spec S --out DIR --cell i`; the task that finishes the last cell writes
# DIR/study.csv, findings.md and the charts (any later run of the same command rewrites them identically). Every
# option after the script name goes to `jwm study` unchanged; the script adds --cell and --launcher (srun).
# Requeue-safe: a cell's state is on disk (Note [Study cells], trainer/study.h) — a requeued task skips what is
# done, resumes its training from its checkpoint (`jwm train --resume`) and its evaluation from its records.
# Stopping: on SIGTERM (preemption, `scontrol requeue`: Slurm signals every process of the job) the runner passes
# SIGTERM to the running child (the trainer checkpoints after its step) and exits 0. Near the time limit
# (--signal=B:USR1@300) this script passes SIGTERM to the runner the same way and requeues its own task.
# Env: JWM (the jwm binary; default: jwm on PATH, else build/tools/jwm under the submit directory),
#      JWM_SRUN_MPI (srun --mpi plugin, default pmix).
#SBATCH --job-name=jwm-study
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=2
#SBATCH --cpus-per-task=1
#SBATCH --time=24:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --signal=B:USR1@300
#SBATCH --output=%x-%A_%a.out
set -uo pipefail
me=study.sbatch
if [ -z "${SLURM_JOB_ID:-}" ]; then
  echo "$me: error: not running under Slurm (SLURM_JOB_ID is unset): submit it with 'sbatch [--array=0-N] slurm/$me" \
       "--spec S --out DIR'; without Slurm run 'jwm study --spec S --out DIR' directly" >&2
  exit 2
fi
JWM=${JWM:-$(command -v jwm || echo "${SLURM_SUBMIT_DIR:-.}/build/tools/jwm")}
[ -x "$JWM" ] || { echo "$me: error: jwm binary '$JWM' not found or not executable: set JWM=/path/to/jwm" >&2; exit 2; }
for a in "$@"; do
  case "$a" in
    --cell | --cell=* | --launcher | --launcher=*)
      echo "$me: error: $a: the script sets --cell (the array task) and --launcher (srun) itself" >&2; exit 2 ;;
  esac
done
threads=${SLURM_CPUS_PER_TASK:-1}
export OMP_NUM_THREADS=$threads
args=("$@")
[ -n "${SLURM_ARRAY_TASK_ID:-}" ] && args+=(--cell "$SLURM_ARRAY_TASK_ID")
# Slurm >= 22.05 srun does not inherit --cpus-per-task from the allocation: pass it.
launcher="srun --mpi=${JWM_SRUN_MPI:-pmix} --kill-on-bad-exit=1 --cpus-per-task=$threads"
task=$SLURM_JOB_ID${SLURM_ARRAY_TASK_ID:+ (array task $SLURM_ARRAY_TASK_ID)}
echo "$me: job $task (restart ${SLURM_RESTART_COUNT:-0}) on ${SLURM_JOB_NUM_NODES:-1} node(s) x" \
     "${SLURM_NTASKS:-1} task(s): $JWM study ${args[*]}"
stop_signal="" interrupted=0
on_signal() {
  stop_signal=$1 interrupted=1
  echo "$me: SIG$1 at $(date -u +%FT%TZ): the running training checkpoints after its step, the study stops"
  [ -n "${study_pid:-}" ] && kill -TERM "$study_pid" 2> /dev/null
}
trap 'on_signal USR1' USR1
trap 'on_signal TERM' TERM
"$JWM" study "${args[@]}" --launcher "$launcher" &
study_pid=$!
while :; do
  interrupted=0
  wait "$study_pid"
  rc=$?
  [ $interrupted = 1 ] && [ $rc -gt 128 ] && continue
  break
done
echo "$me: jwm study exited with status $rc"
if [ "$stop_signal" = USR1 ] && [ $rc = 0 ]; then
  id=${SLURM_ARRAY_JOB_ID:+${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}}
  echo "$me: requeueing ${id:-$SLURM_JOB_ID} to continue"
  scontrol requeue "${id:-$SLURM_JOB_ID}"
fi
exit $rc
