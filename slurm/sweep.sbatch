#!/usr/bin/env bash
# sweep.sbatch — evaluate a set of checkpoints with `jwm eval`: one checkpoint per job-array task, or all of them in
# turn in one job; the episodes of each evaluation are spread over the job's tasks (srun).
#
#   n=$(ls -d run/checkpoints/epoch-* | wc -l)
#   sbatch --array=0-$((n - 1)) slurm/sweep.sbatch --config C --checkpoints 'run/checkpoints/epoch-*' --out DIR [eval options]
#   sbatch slurm/sweep.sbatch --config C --checkpoints 'run/checkpoints/epoch-*' --out DIR   # one job, in turn
#
# --checkpoints takes a shell glob (quoted) or a file listing one checkpoint per line; matches are taken in version
# order (epoch-2 before epoch-10), array task i evaluates the i-th. Checkpoint K's evaluation is written to
# DIR/<basename of K> (`jwm eval --out`), or, when checkpoints share a basename ('runs/*/checkpoints/latest'), to
# DIR/<K with every / replaced by _> — as `jwm sweep` names its cells; names that would still collide are an
# error. `jwm eval` keys each DIR/<name> by the checkpoint's content, so a name that later means another
# checkpoint (a `latest` that moved on) is refused, never reported as the old one. Everything else goes to
# `jwm eval` unchanged.
# Requeue-safe: `jwm eval` appends a record per finished episode and a rerun resumes, so a preempted task that
# Slurm requeues (--requeue) continues its evaluation.
# Env: JWM (the jwm binary; default: jwm on PATH, else build/tools/jwm under the submit directory),
#      JWM_SRUN_MPI (srun --mpi plugin, default pmix).
#SBATCH --job-name=jwm-sweep
#SBATCH --nodes=1
#SBATCH --ntasks-per-node=2
#SBATCH --cpus-per-task=1
#SBATCH --time=12:00:00
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=%x-%A_%a.out
set -euo pipefail
me=sweep.sbatch
if [ -z "${SLURM_JOB_ID:-}" ]; then
  echo "$me: error: not running under Slurm (SLURM_JOB_ID is unset): submit it with 'sbatch [--array=0-N] slurm/$me ...';" \
       "without Slurm run 'jwm eval' or 'jwm sweep' directly or under mpirun" >&2
  exit 2
fi
JWM=${JWM:-$(command -v jwm || echo "${SLURM_SUBMIT_DIR:-.}/build/tools/jwm")}
[ -x "$JWM" ] || { echo "$me: error: jwm binary '$JWM' not found or not executable: set JWM=/path/to/jwm" >&2; exit 2; }

spec="" out="" pass=()
while [ $# -gt 0 ]; do
  case "$1" in
    --checkpoints) spec=${2:-}; shift 2 || shift ;;
    --checkpoints=*) spec=${1#--checkpoints=}; shift ;;
    --out) out=${2:-}; shift 2 || shift ;;
    --out=*) out=${1#--out=}; shift ;;
    --checkpoint | --checkpoint=*)
      echo "$me: error: give --checkpoints GLOB|LIST (the script passes --checkpoint to jwm eval itself)" >&2; exit 2 ;;
    *) pass+=("$1"); shift ;;
  esac
done
[ -n "$spec" ] || { echo "$me: error: --checkpoints GLOB|LIST is required" >&2; exit 2; }
[ -n "$out" ] || { echo "$me: error: --out DIR is required (checkpoint K is evaluated into DIR/<basename of K>)" >&2; exit 2; }
if [ -f "$spec" ]; then
  mapfile -t ckpts < <(grep -v '^[[:space:]]*$' "$spec" | sort -V)
else
  # shellcheck disable=SC2206  # the glob is meant to expand here
  mapfile -t ckpts < <(compgen -G "$spec" | sort -V || true)
fi
[ ${#ckpts[@]} -gt 0 ] || { echo "$me: error: --checkpoints '$spec' matches no checkpoint" >&2; exit 2; }

# One output directory per checkpoint, named before the array selection (every task must see the same names).
declare -A uses=() owner=()
names=()
for k in "${ckpts[@]}"; do b=$(basename "${k%/}"); uses[$b]=$((${uses[$b]:-0} + 1)); done
for k in "${ckpts[@]}"; do
  n=$(basename "${k%/}")
  if [ "${uses[$n]}" -gt 1 ]; then
    n=${k%/}
    while [ "${n#./}" != "$n" ]; do n=${n#./}; done
    while [ "${n#/}" != "$n" ]; do n=${n#/}; done
    n=${n//\//_}
  fi
  if [ -n "${owner[$n]:-}" ]; then
    echo "$me: error: --checkpoints: ${owner[$n]} and $k would share the output directory '$out/$n':" \
         "expected checkpoints whose names or paths differ" >&2
    exit 2
  fi
  owner[$n]=$k
  names+=("$n")
done

if [ -n "${SLURM_ARRAY_TASK_ID:-}" ]; then
  i=$SLURM_ARRAY_TASK_ID
  if [ "$i" -ge ${#ckpts[@]} ]; then
    echo "$me: error: array task $i but '$spec' has only ${#ckpts[@]} checkpoints (use --array=0-$((${#ckpts[@]} - 1)))" >&2
    exit 2
  fi
  ckpts=("${ckpts[i]}") names=("${names[i]}")
fi

threads=${SLURM_CPUS_PER_TASK:-1}
export OMP_NUM_THREADS=$threads
mkdir -p "$out"
for i in "${!ckpts[@]}"; do
  k=${ckpts[i]} o="$out/${names[i]}"
  echo "$me: job $SLURM_JOB_ID${SLURM_ARRAY_TASK_ID:+ (array task $SLURM_ARRAY_TASK_ID)} (restart ${SLURM_RESTART_COUNT:-0})" \
       "on ${SLURM_JOB_NUM_NODES:-1} node(s) x ${SLURM_NTASKS:-1} task(s): $JWM eval --checkpoint $k --out $o ${pass[*]}"
  srun --mpi="${JWM_SRUN_MPI:-pmix}" --kill-on-bad-exit=1 --cpus-per-task="$threads" "$JWM" eval --checkpoint "$k" \
    --out "$o" "${pass[@]}"
done
