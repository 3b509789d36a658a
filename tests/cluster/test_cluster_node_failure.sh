#!/usr/bin/env bash
# test_cluster_node_failure.sh — a node dies during training (tests/cluster/netns_cluster.sh, Note [Lost node]):
# 2 ranks on 2 network-namespace nodes train the Wall cpu config (debug-sized); after the second epoch's
# checkpoint node 2 loses power (its link goes down, then every process on it is killed at once: nothing it sends
# while dying reaches node 1). Checked:
#  * the job ends within the bound: 30 s from the power loss to mpirun's exit (keepalive 5 s idle + 3 probes 2 s
#    apart = 11 s to declare the node lost, the rest for mpirun to kill the surviving ranks on a loaded machine),
#    non-zero, with a message naming the lost node's hostname;
#  * no checkpoint is damaged: every checkpoint the run left is byte-identical to the same checkpoint of an
#    uninterrupted run (2 ranks on one node; bit-identical across transports, test_cluster_train.sh), `latest`
#    names one of them, and no half-written directory looks like a checkpoint;
#  * after the node is back, `--resume` on the cluster continues from the last complete checkpoint and ends with
#    the uninterrupted run's parameters and losses from that point on.
# Usage: bash test_cluster_node_failure.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" cluster_node_failure
need_mpirun
. "$SRC/tests/cluster/netns_cluster.sh"
BOUND_S=30

CLI_CLEANUP=netns_cluster_stop
trap 'exit 143' TERM INT HUP  # a stopped test (ctest, ^C) still tears the cluster down (the EXIT trap)
NC_SLOTS=1
netns_cluster_start "$T/c" 2 10gbit
rc=$?
[ $rc = 0 ] || exit $rc  # 77: skipped, with the SKIP line naming what is missing

"$JWM" gen-data --env wall --out "$T/wall.h5" --episodes 12 --steps 45 --seed 3 --quiet > "$T/gen.log" 2>&1 \
  || { echo "FAIL: gen-data: $(cat "$T/gen.log")"; exit 1; }
"$JWM" cache --data "$T/wall.h5" --out "$T/cache.h5" --encoder pyramid --grid 2 --quiet > "$T/cache.log" 2>&1 \
  || { echo "FAIL: cache: $(cat "$T/cache.log")"; exit 1; }
RUN=(--config "$SRC/configs/train/wall_cpu.yaml" --set data.cache="$T/cache.h5" --set predictor.depth=2
     --set optimization.epochs=16 --set optimization.iterations_per_epoch=3 --set optimization.global_batch=4
     --set training.val_every=0 --quiet)
losses() { $PY -c 'import json,sys; [print(json.loads(l)["step"], repr(json.loads(l)["loss"])) for l in open(sys.argv[1])]' "$1"; }

# the uninterrupted reference: 2 ranks on one node
timeout 900 mpirun --oversubscribe -n 2 "$JWM" train "${RUN[@]}" --run-dir "$T/ref" > "$T/ref.log" 2>&1 \
  || { echo "FAIL: reference run: $(tail -3 "$T/ref.log")"; exit 1; }

# ---- the cluster run; node 2 loses power after epoch 2's checkpoint
netns_cluster_mpirun -n 2 "$JWM" train "${RUN[@]}" --run-dir "$T/run" > "$T/run.log" 2>&1 &
mpirun_pid=$!
for i in $(seq 3000); do [ -e "$T/run/checkpoints/epoch-0002" ] && break; kill -0 $mpirun_pid 2> /dev/null || break; sleep 0.1; done
[ -e "$T/run/checkpoints/epoch-0002" ] || { echo "FAIL: the cluster run never reached epoch 2: $(tail -5 "$T/run.log")"; exit 1; }
t0=$(date +%s.%N)
killed=$(netns_cluster_kill_node 2)
echo "power loss of ${NC_HOSTS[1]}: $killed processes killed"
for i in $(seq $((BOUND_S * 10 + 300))); do kill -0 $mpirun_pid 2> /dev/null || break; sleep 0.1; done
t1=$(date +%s.%N)
if kill -0 $mpirun_pid 2> /dev/null; then
  fail "the job still runs $BOUND_S s + 30 s after the power loss"
  kill -KILL $mpirun_pid
fi
wait $mpirun_pid
st=$?
took=$("$PY" -c "import sys; print(round(float(sys.argv[2]) - float(sys.argv[1]), 1))" "$t0" "$t1")
[ $st != 0 ] || fail "the job lost a node and exited 0"
"$PY" -c "import sys; sys.exit(not float(sys.argv[1]) <= float(sys.argv[2]))" "$took" $BOUND_S \
  && ok "the job ended $took s after the power loss (bound $BOUND_S s), status $st" \
  || fail "the job ended $took s after the power loss: the bound is $BOUND_S s"
grep -q "lost communication with a remote daemon" "$T/run.log" && grep -q "on node ${NC_HOSTS[1]}" "$T/run.log" \
  && ok "the message names the lost node: $(grep "Remote daemon" "$T/run.log" | tr -s ' ')" \
  || fail "no message naming the lost node ${NC_HOSTS[1]}: $(tail -12 "$T/run.log")"

# ---- no checkpoint damaged
n=0
for d in "$T/run/checkpoints"/*; do
  b=$(basename "$d")
  [ "$b" = latest ] && continue
  case "$b" in epoch-[0-9][0-9][0-9][0-9]) ;; *) fail "checkpoints/$b: not a checkpoint name (a half-written directory?)"; continue ;; esac
  for f in model.safetensors optim.safetensors model.json norm_stats.json; do
    cmp -s "$d/$f" "$T/ref/checkpoints/$b/$f" || fail "checkpoint $b/$f differs from the uninterrupted run's"
  done
  n=$((n + 1))
done
last=$(readlink "$T/run/checkpoints/latest")
[ -f "$T/run/checkpoints/$last/model.json" ] || fail "latest -> '$last': not a complete checkpoint"
[ $n -ge 2 ] && ok "$n checkpoints left, each identical to the uninterrupted run's; latest -> $last" \
  || fail "only $n checkpoints left"
[ "$last" = epoch-0016 ] && fail "the run finished before the node died: nothing was tested"

# ---- the node is back: resume on the cluster from the last complete checkpoint
netns_cluster_boot_node 2
netns_cluster_exec 1 timeout 900 mpirun --hostfile "$NC_HOSTFILE" "${NC_MPI_ARGS[@]}" -n 2 "$JWM" train --run-dir "$T/run" --resume --quiet > "$T/resume.log" 2>&1 \
  || fail "resume after the node failure: $(tail -3 "$T/resume.log")"
cmp -s "$T/run/checkpoints/epoch-0016/model.safetensors" "$T/ref/checkpoints/epoch-0016/model.safetensors" \
  && ok "resumed from $last: final parameters bit-identical to the uninterrupted run" \
  || fail "resumed run's final parameters differ from the uninterrupted run's"
losses "$T/ref/train.jsonl" > "$T/ref.loss"
losses "$T/run/train.jsonl" | "$PY" -c "
import sys
ref = dict(l.split(' ', 1) for l in open(sys.argv[1]))
got = {}
for l in sys.stdin:
    s, v = l.split(' ', 1)
    got[s] = v  # the resumed run rewrites the steps after the checkpoint
bad = [s for s in ref if got.get(s) != ref[s]]
sys.exit(f'losses differ at steps {bad[:5]}' if bad else 0)" "$T/ref.loss" \
  && ok "losses from the resume point on equal the uninterrupted run's" || fail "losses after resume differ"

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
