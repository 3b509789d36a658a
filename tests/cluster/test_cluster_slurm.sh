#!/usr/bin/env bash
# test_cluster_slurm.sh — slurm/train.sbatch on a 2-node Slurm (tests/cluster/slurm_netns.sh: slurmctld on node 1,
# one slurmd per network-namespace node, each with its own hostname), 2 nodes x 2 tasks, MPI over TCP between the
# nodes, srun --mpi=pmix (the plugin Debian's slurm-wlm build provides), on a small Wall cache:
#  * `sbatch -N 2` trains across both nodes; `scontrol requeue` mid-run resumes, and the losses and final
#    parameters equal an uninterrupted 4-rank `mpirun` on one node bit for bit;
#  * node failure: node 2 loses power mid-run (netns_cluster_kill_node: its slurmd dies with it); Slurm marks it
#    DOWN (SlurmdTimeout 10 s), ends and requeues the job within 180 s (measured 50–53 s: the timeout, a ping
#    interval, and KillWait 30 s for the surviving tasks, stuck in the all-reduce); once the node is back (slurmd
#    restarted after a "reboot" that clears its local directory) the job runs again with --resume and completes
#    with the uninterrupted run's final parameters.
# Usage: bash test_cluster_slurm.sh <path-to-jwm> <source-dir>
set -u
JWM=$(realpath "$1")
SRC=$(realpath "$2")
export JWM
. "$SRC/tests/cli/cli_test_lib.sh" cluster_slurm
chmod 755 "$T"  # munged needs every directory above its socket to be searchable by all
need_mpirun
. "$SRC/tests/cluster/netns_cluster.sh"
. "$SRC/tests/cli/slurm_cluster.sh"
. "$SRC/tests/cluster/slurm_netns.sh"
CLI_CLEANUP='slurm_netns_stop; netns_cluster_stop'
trap 'exit 143' TERM INT HUP  # a stopped test (ctest, ^C) still tears the cluster down (the EXIT trap)
NC_SLOTS=2
netns_cluster_start "$T/c" 2 10gbit
rc=$?
[ $rc = 0 ] || exit $rc  # 77: skipped, with the SKIP line naming what is missing

"$JWM" gen-data --env wall --out "$T/wall.h5" --episodes 12 --steps 45 --seed 3 --quiet > "$T/gen.log" 2>&1 \
  || { echo "FAIL: gen-data: $(cat "$T/gen.log")"; exit 1; }
"$JWM" cache --data "$T/wall.h5" --out "$T/cache.h5" --encoder pyramid --grid 2 --quiet > "$T/cache.log" 2>&1 \
  || { echo "FAIL: cache: $(cat "$T/cache.log")"; exit 1; }
EPOCHS=8 ITERS=6
RUN=(--config "$SRC/configs/train/wall_cpu.yaml" --set data.cache="$T/cache.h5" --set predictor.depth=2
     --set optimization.epochs=$EPOCHS --set optimization.iterations_per_epoch=$ITERS --set optimization.global_batch=4
     --set training.val_every=0)
final=$(printf 'epoch-%04d' $EPOCHS)
losses() { $PY -c 'import json,sys; [print(json.loads(l)["step"], repr(json.loads(l)["loss"])) for l in open(sys.argv[1])]' "$1"; }

timeout 900 mpirun --oversubscribe -n 4 "$JWM" train "${RUN[@]}" --run-dir "$T/ref" --quiet > "$T/ref.log" 2>&1 \
  || { echo "FAIL: reference run: $(tail -5 "$T/ref.log")"; exit 1; }
losses "$T/ref/train.jsonl" > "$T/ref.loss"

slurm_netns_start "$T/slurm" || exit 1
# the ranks reach each other over the cluster's links only
export OMPI_MCA_btl_tcp_if_include=$NC_SUBNET.0/24 OMPI_MCA_oob_tcp_if_include=$NC_SUBNET.0/24

wait_checkpoint() {  # RUN_DIR JOB: until a checkpoint exists and the job still runs (0), or it is too late (1)
  local i
  for i in $(seq 1500); do
    [ -e "$1/checkpoints/$final" ] && return 1
    [ -e "$1/checkpoints/latest" ] && [ "$(slurm_job_field "$2" JobState)" = RUNNING ] && return 0
    sleep 0.2
  done
  return 1
}
check_final() {  # NAME RUN_DIR JOB LOG
  local st restarts
  st=$(slurm_wait_state "$3" 900)
  restarts=$(slurm_job_field "$3" Restarts)
  [ "$st" = COMPLETED ] && [ "${restarts:-0}" -ge 1 ] && ok "$1: job $3 requeued and completed (Restarts=$restarts)" \
    || { fail "$1: job $3 ended $st with Restarts=$restarts: $(tail -5 "$4")"; slurm_logs; }
  grep -q "on 2 node(s) x 4 task(s)" "$4" && ok "$1: ran on 2 nodes x 4 tasks" || fail "$1: not on 2 nodes: $(grep -m1 'train.sbatch: job' "$4")"
  grep "restart 1" "$4" | grep -q -- "--resume" || fail "$1: the second run was not started with --resume"
  cmp -s "$T/ref/checkpoints/$final/model.safetensors" "$2/checkpoints/$final/model.safetensors" \
    && ok "$1: final parameters identical to the uninterrupted one-node run" || fail "$1: final parameters differ"
}

# ---- sbatch -N 2, then scontrol requeue mid-run
J=$(slurm_submit --chdir="$T" -o "$T/req-%j.out" -N 2 --ntasks-per-node 2 "$SRC/slurm/train.sbatch" "${RUN[@]}" --run-dir "$T/req")
nodes=$(slurm_job_field "$J" NodeList)
if wait_checkpoint "$T/req" "$J"; then
  echo "job $J on $(slurm_job_field "$J" NodeList): requeue after $(readlink "$T/req/checkpoints/latest")"
  scontrol requeue "$J"
  st=$(slurm_wait_state "$J" 120 PENDING)
  [ "$st" = PENDING ] || fail "requeue: job $J is $st, expected PENDING"
  slurm_release_requeued "$J"
  check_final requeue "$T/req" "$J" "$T/req-$J.out"
  losses "$T/req/train.jsonl" > "$T/req.loss"
  cmp -s "$T/ref.loss" "$T/req.loss" && ok "requeue: loss trajectory bit-identical ($(wc -l < "$T/req.loss") steps)" \
    || fail "requeue: losses differ: $(diff "$T/ref.loss" "$T/req.loss" | head -4)"
else
  fail "requeue: job $J never had a checkpoint while running: $(tail -5 "$T/req-$J.out" 2> /dev/null)"; slurm_logs
fi

# ---- node failure under Slurm
J=$(slurm_submit --chdir="$T" -o "$T/nf-%j.out" -N 2 --ntasks-per-node 2 "$SRC/slurm/train.sbatch" "${RUN[@]}" --run-dir "$T/nf")
if wait_checkpoint "$T/nf" "$J"; then
  t0=$(date +%s)
  echo "job $J: power loss of ${NC_HOSTS[1]} after $(readlink "$T/nf/checkpoints/latest"): $(netns_cluster_kill_node 2) processes killed"
  st=$(slurm_wait_state "$J" 180 PENDING)
  echo "job $J is $st $(( $(date +%s) - t0 )) s after the power loss; node ${NC_HOSTS[1]}: $(sinfo -h -n "${NC_HOSTS[1]}" -o '%T (%E)')"
  [ "$st" = PENDING ] || fail "node failure: job $J is $st, expected PENDING (requeued)"
  netns_cluster_boot_node 2
  slurm_netns_start_slurmd 2 reboot
  slurm_release_requeued "$J"
  check_final "node failure" "$T/nf" "$J" "$T/nf-$J.out"
else
  fail "node failure: job $J never had a checkpoint while running"; slurm_logs
fi

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
