#!/usr/bin/env bash
# train.sbatch — `jwm train` data-parallel over nodes x tasks (srun), requeued on preemption and near the time limit.
#
#   sbatch [-N nodes --ntasks-per-node n -c threads -t time] slurm/train.sbatch --config C --run-dir D [train options]
#   e.g. the paper's Wall launch (2 nodes x 8 tasks): sbatch -N 2 --ntasks-per-node 8 -c 16 slurm/train.sbatch ...
#
# Every option after the script name goes to `jwm train` unchanged; `--resume` is added when D already holds a
# checkpoint, so a requeued job continues the run (the trainer's resume is bit-exact for the same task count). A
# `latest` that dangles (its checkpoint deleted) also gets `--resume`, which the trainer refuses with one line: a
# requeued job never starts the run over in D (nor would a fresh run: D belongs to one run, trainer/run_dir.h).
# The job ends FAILED whenever the trainer fails, after a signal too: only a trainer that checkpointed and exited
# 0 after SIGUSR1 is requeued.
# Stopping: the trainer finishes its step, checkpoints and exits 0 on SIGTERM or SIGUSR1.
#  * Preemption / `scontrol requeue`: Slurm sends SIGTERM to every process of the job, waits KillWait seconds
#    (cluster setting; must cover one step + a checkpoint write) and requeues the job (--requeue).
#  * Time limit: --signal=B:USR1@300 delivers SIGUSR1 to this script 300 s before the limit; it forwards it to the
#    tasks and, once the trainer has checkpointed, requeues its own job (`scontrol requeue`) to continue.
# Env: JWM (the jwm binary; default: jwm on PATH, else build/tools/jwm under the submit directory),
#      JWM_SRUN_MPI (srun --mpi plugin, default pmix).
#SBATCH --job-name=jwm-train
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=2
#SBATCH --cpus-per-task=1
#SBATCH --time=24:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --signal=B:USR1@300
#SBATCH --output=%x-%j.out
set -uo pipefail
me=train.sbatch
if [ -z "${SLURM_JOB_ID:-}" ]; then
  echo "$me: error: not running under Slurm (SLURM_JOB_ID is unset): submit it with 'sbatch slurm/$me ...';" \
       "without Slurm run 'jwm train' directly (one process) or under mpirun" >&2
  exit 2
fi
JWM=${JWM:-$(command -v jwm || echo "${SLURM_SUBMIT_DIR:-.}/build/tools/jwm")}
[ -x "$JWM" ] || { echo "$me: error: jwm binary '$JWM' not found or not executable: set JWM=/path/to/jwm" >&2; exit 2; }

run_dir="" resume=1
args=("$@")
for ((i = 0; i < ${#args[@]}; i++)); do
  case "${args[i]}" in
    --run-dir) run_dir=${args[i + 1]:-} ;;
    --run-dir=*) run_dir=${args[i]#--run-dir=} ;;
    --resume) resume=0 ;;  # already asked for
  esac
done
[ -n "$run_dir" ] || { echo "$me: error: --run-dir D is required (the run's checkpoints decide whether to resume)" >&2; exit 2; }
# The trainer's latest checkpoint (data/checkpoint.h layout, written atomically: it exists only when complete), or
# a dangling `latest`: then --resume, so that the trainer refuses it instead of a fresh run starting over.
if [ $resume = 1 ] && { [ -f "$run_dir/checkpoints/latest/model.json" ] || [ -L "$run_dir/checkpoints/latest" ]; }; then
  args+=(--resume)
fi

threads=${SLURM_CPUS_PER_TASK:-1}
export OMP_NUM_THREADS=$threads
echo "$me: job $SLURM_JOB_ID (restart ${SLURM_RESTART_COUNT:-0}) on ${SLURM_JOB_NUM_NODES:-1} node(s) x" \
     "${SLURM_NTASKS:-1} task(s), $threads thread(s) each: $JWM train ${args[*]}"

stop_signal="" interrupted=0
on_signal() {
  stop_signal=$1 interrupted=1
  echo "$me: SIG$1 at $(date -u +%FT%TZ): the trainer checkpoints after its current step and stops"
  [ -n "${srun_pid:-}" ] && kill -"$1" "$srun_pid" 2> /dev/null
}
trap 'on_signal USR1' USR1
trap 'on_signal TERM' TERM

# Slurm >= 22.05 srun does not inherit --cpus-per-task from the allocation: pass it.
srun --mpi="${JWM_SRUN_MPI:-pmix}" --kill-on-bad-exit=1 --cpus-per-task="$threads" "$JWM" train "${args[@]}" &
srun_pid=$!
# `wait` returns early (status > 128) when a trapped signal arrives: then wait again for srun's own status (bash
# keeps the status of a child that has exited meanwhile).
while :; do
  interrupted=0
  wait "$srun_pid"
  rc=$?
  [ $interrupted = 1 ] && [ $rc -gt 128 ] && continue
  break
done
echo "$me: jwm train exited with status $rc"

if [ "$stop_signal" = USR1 ] && [ $rc = 0 ]; then
  # Near the time limit, the trainer checkpointed: go round again.
  echo "$me: requeueing job $SLURM_JOB_ID to continue from the checkpoint"
  scontrol requeue "$SLURM_JOB_ID"
fi
exit $rc
