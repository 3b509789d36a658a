#!/usr/bin/env bash
# cluster_train_check.sh — correctness over TCP at the Wall `cpu` size: the Wall cpu config (configs/train/
# wall_cpu.yaml, unchanged model) trained for EPOCHS x ITERS steps by 4 ranks on one node (shared memory), on 2
# netns nodes and on 4 netns nodes (MPI over TCP, 10 Gbit/s tbf links; tests/cluster/netns_cluster.sh); the final
# model and optimizer state must be bit-identical (the reduction order depends on the rank count and message sizes,
# not on the transport). Root only (namespaces). The ctest version (tests/cluster/test_cluster_train.sh) runs the
# same comparison at debug size.
#   sudo bash scripts/cluster_train_check.sh [--epochs 3] [--iters 100] [--episodes 96]
set -euo pipefail
cd "$(dirname "$0")/.."
SRC=$PWD
JWM=${JWM:-$SRC/build/tools/jwm}
epochs=3 iters=100 episodes=96
while [ $# -gt 0 ]; do
  case "$1" in
    --epochs) epochs=$2 ;; --iters) iters=$2 ;; --episodes) episodes=$2 ;;
    *) echo "cluster_train_check.sh: unknown option '$1'" >&2; exit 2 ;;
  esac
  shift 2
done
[ -x "$JWM" ] || { echo "cluster_train_check.sh: error: jwm binary '$JWM' not found: build first or set JWM" >&2; exit 2; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 OMP_WAIT_POLICY=passive
. "$SRC/tests/cluster/netns_cluster.sh"
work=$(mktemp -d /tmp/jwm_cluster_train.XXXXXX)
trap 'netns_cluster_stop; rm -rf "$work"' EXIT
trap 'exit 143' TERM INT HUP
NC_SLOTS=1
netns_cluster_start "$work/c" 4 10gbit
"$JWM" gen-data --env wall --out "$work/wall.h5" --episodes "$episodes" --seed 1 --quiet
"$JWM" cache --data "$work/wall.h5" --out "$work/cache.h5" --encoder pyramid --grid 2 --quiet
RUN=(--config "$SRC/configs/train/wall_cpu.yaml" --set data.cache="$work/cache.h5" --set optimization.epochs="$epochs"
     --set optimization.iterations_per_epoch="$iters" --quiet)
t0=$(date +%s.%N)
mpirun --oversubscribe --bind-to none -n 4 "$JWM" train "${RUN[@]}" --run-dir "$work/one" > "$work/one.log" 2>&1
t1=$(date +%s.%N)
printf '%s slots=2\n' "${NC_HOSTS[0]}" "${NC_HOSTS[1]}" > "$work/two_nodes"
netns_cluster_exec 1 mpirun --hostfile "$work/two_nodes" "${NC_MPI_ARGS[@]}" -n 4 "$JWM" train "${RUN[@]}" \
  --run-dir "$work/two" > "$work/two.log" 2>&1
t2=$(date +%s.%N)
netns_cluster_exec 1 mpirun --hostfile "$NC_HOSTFILE" "${NC_MPI_ARGS[@]}" -n 4 "$JWM" train "${RUN[@]}" \
  --run-dir "$work/four" > "$work/four.log" 2>&1
t3=$(date +%s.%N)
ck=checkpoints/latest
rc=0
for run in two four; do
  for f in model.safetensors optim.safetensors; do
    if cmp -s "$work/one/$ck/$f" "$work/$run/$ck/$f"; then echo "ok: $run nodes: $f bit-identical to one node"
    else echo "FAIL: $run nodes: $f differs from the one-node run"; rc=1; fi
  done
done
steps=$(grep -o '"global_step": *[0-9]*' "$work/one/$ck/trainer_state.json" | head -1 | grep -o '[0-9]*$' || echo "?")
echo "cluster_train_check.sh: $((epochs * iters)) steps (trainer_state global_step $steps), 4 ranks; wall time one node $(echo "$t1 - $t0" | bc) s, 2 nodes $(echo "$t2 - $t1" | bc) s, 4 nodes $(echo "$t3 - $t2" | bc) s; load $(cut -d' ' -f1 /proc/loadavg)"
exit $rc
