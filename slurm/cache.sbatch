#!/usr/bin/env bash
# cache.sbatch — `jwm cache` over the job's tasks: encode every frame of a trajectory dataset into a feature cache.
#
#   sbatch [-N nodes --ntasks-per-node n -c threads] slurm/cache.sbatch --data wall.h5 --out wall_cache.h5 [cache options]
#
# Every option after the script name goes to `jwm cache` unchanged. The cache is the same file for any task count.
# Requeue-safe: `jwm cache` keeps each finished episode in OUT.parts/ and a rerun with the same options resumes, so a
# preempted job that Slurm requeues (--requeue) continues where it stopped instead of starting over.
# Env: JWM (the jwm binary; default: jwm on PATH, else build/tools/jwm under the submit directory),
#      JWM_SRUN_MPI (srun --mpi plugin, default pmix).
#SBATCH --job-name=jwm-cache
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=2
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=%x-%j.out
set -euo pipefail
me=cache.sbatch
if [ -z "${SLURM_JOB_ID:-}" ]; then
  echo "$me: error: not running under Slurm (SLURM_JOB_ID is unset): submit it with 'sbatch slurm/$me ...';" \
       "without Slurm run 'jwm cache' directly or under mpirun" >&2
  exit 2
fi
JWM=${JWM:-$(command -v jwm || echo "${SLURM_SUBMIT_DIR:-.}/build/tools/jwm")}
[ -x "$JWM" ] || { echo "$me: error: jwm binary '$JWM' not found or not executable: set JWM=/path/to/jwm" >&2; exit 2; }
threads=${SLURM_CPUS_PER_TASK:-1}
export OMP_NUM_THREADS=$threads
echo "$me: job $SLURM_JOB_ID (restart ${SLURM_RESTART_COUNT:-0}) on ${SLURM_JOB_NUM_NODES:-1} node(s) x" \
     "${SLURM_NTASKS:-1} task(s), $threads thread(s) each: $JWM cache $*"
# Slurm >= 22.05 srun does not inherit --cpus-per-task from the allocation: pass it.
exec srun --mpi="${JWM_SRUN_MPI:-pmix}" --kill-on-bad-exit=1 --cpus-per-task="$threads" "$JWM" cache "$@"
