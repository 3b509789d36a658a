#!/usr/bin/env bash
# gen-data.sbatch — `jwm gen-data` over the job's tasks: generate a trajectory dataset (episodes spread over ranks).
#
#   sbatch [-N nodes --ntasks-per-node n] slurm/gen-data.sbatch --env wall --out wall.h5 [gen-data options]
#
# Every option after the script name goes to `jwm gen-data` unchanged; the dataset is the same file for any task
# count. A requeued job regenerates from scratch (the writer only ever leaves OUT.partial, never a complete-looking
# OUT), so preemption costs the lost work but never yields a bad file.
# Env: JWM (the jwm binary; default: jwm on PATH, else build/tools/jwm under the submit directory),
#      JWM_SRUN_MPI (srun --mpi plugin, default pmix).
#SBATCH --job-name=jwm-gen-data
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=2
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=%x-%j.out
set -euo pipefail
me=gen-data.sbatch
if [ -z "${SLURM_JOB_ID:-}" ]; then
  echo "$me: error: not running under Slurm (SLURM_JOB_ID is unset): submit it with 'sbatch slurm/$me ...';" \
       "without Slurm run 'jwm gen-data' directly or under mpirun" >&2
  exit 2
fi
JWM=${JWM:-$(command -v jwm || echo "${SLURM_SUBMIT_DIR:-.}/build/tools/jwm")}
[ -x "$JWM" ] || { echo "$me: error: jwm binary '$JWM' not found or not executable: set JWM=/path/to/jwm" >&2; exit 2; }
threads=${SLURM_CPUS_PER_TASK:-1}
export OMP_NUM_THREADS=$threads
echo "$me: job $SLURM_JOB_ID (restart ${SLURM_RESTART_COUNT:-0}) on ${SLURM_JOB_NUM_NODES:-1} node(s) x" \
     "${SLURM_NTASKS:-1} task(s), $threads thread(s) each: $JWM gen-data $*"
exec srun --mpi="${JWM_SRUN_MPI:-pmix}" --kill-on-bad-exit=1 --cpus-per-task="$threads" "$JWM" gen-data "$@"
