#!/usr/bin/env bash
# test_cluster_train.sh — multi-node for real, on network-namespace nodes (tests/cluster/netns_cluster.sh):
#  * the cluster: every node has its own hostname and address, the machine's own namespace gets nothing, the
#    links are shaped (a 100 Mbit/s link delivers at most that in `jwm bench comm`, unshaped several times more),
#    and the teardown removes every namespace it made, also when the script using it fails;
#  * correctness over TCP: the Wall cpu config (debug-sized) on 4 ranks over 2 nodes and over 4 nodes (TCP BTL
#    only, 10 Gbit/s links) gives parameters and optimizer state bit-identical to 4 ranks on one node (shared
#    memory): MPI_Iallreduce's algorithm and order depend on the rank count and the message size, not on the
#    transport or the placement (docs/training.md, "Across nodes").
# Usage: bash test_cluster_train.sh <path-to-jwm> <source-dir>
set -u
JWM=$1
SRC=$2
. "$SRC/tests/cli/cli_test_lib.sh" cluster_train
need_mpirun
. "$SRC/tests/cluster/netns_cluster.sh"

CLI_CLEANUP=netns_cluster_stop
trap 'exit 143' TERM INT HUP  # a stopped test (ctest, ^C) still tears the cluster down (the EXIT trap)
NC_SLOTS=1
netns_cluster_start "$T/c" 4 100mbit
rc=$?
[ $rc = 0 ] || exit $rc  # 77: skipped, with the SKIP line naming what is missing

# ---- teardown on failure: a script that brings a cluster up and then fails leaves no namespace behind
bash -c ". '$SRC/tests/cluster/netns_cluster.sh'; trap netns_cluster_stop EXIT
         netns_cluster_start '$T/doomed' 2 1gbit > /dev/null && cp '$T/doomed/id' '$T/doomed.id'; false"
if [ -s "$T/doomed.id" ]; then
  left=$(ip netns list | grep -c "^$(cat "$T/doomed.id")-")
  [ "$left" = 0 ] && ok "teardown on failure: no namespace left" || fail "teardown on failure left $left namespaces"
else
  fail "the second cluster did not come up"
fi

# ---- the cluster itself
hosts=$(for i in 1 2 3 4; do netns_cluster_exec "$i" hostname; done | sort -u | wc -l)
[ "$hosts" = 4 ] && ok "4 nodes, 4 hostnames" || fail "nodes share hostnames ($hosts distinct)"
ip -o addr | grep -q "$NC_SUBNET\." && fail "the machine's own namespace holds a cluster address"
netns_cluster_exec 2 ip route | grep -q default && fail "a node has a default route (traffic could leave the machine)"
h=$(netns_cluster_exec 1 timeout 120 mpirun --hostfile "$NC_HOSTFILE" "${NC_MPI_ARGS[@]}" -n 4 hostname 2> "$T/h.err" | sort | tr '\n' ' ')
[ "$h" = "$(printf '%s\n' "${NC_HOSTS[@]}" | sort | tr '\n' ' ')" ] && ok "mpirun across the nodes: $h" \
  || fail "mpirun across nodes gave '$h': $(tail -3 "$T/h.err")"

# ---- shaping: rate per link from the ping-pong (rank 0 on node 1, rank 1 on node 2)
pingpong() {
  netns_cluster_exec 1 timeout 300 mpirun --hostfile "$NC_HOSTFILE" "${NC_MPI_ARGS[@]}" -n 2 "$JWM" bench comm --sizes 8,4M --iters 20 --json \
    > "$T/pp.json" 2> "$T/pp.err" || { fail "bench comm across nodes: $(tail -3 "$T/pp.err")"; echo 0; return; }
  "$PY" -c "
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.startswith('{')]
assert [r['peer_host'] for r in rows] == [sys.argv[2]] * 2, rows
print(rows[1]['rate_gbit_s'])" "$T/pp.json" "${NC_HOSTS[1]}"
}
shaped=$(pingpong)
netns_cluster_set_rate unshaped
unshaped=$(pingpong)
echo "bench comm, node 1 -> node 2, 4 MiB: shaped 100 Mbit/s: $shaped Gbit/s; unshaped: $unshaped Gbit/s"
"$PY" -c "import sys; s, u = map(float, sys.argv[1:]); sys.exit(not (0 < s <= 0.11 and u >= 2 * s))" "$shaped" "$unshaped" \
  && ok "tbf shapes the links (100 Mbit/s: $shaped Gbit/s achieved, unshaped $unshaped)" \
  || fail "shaping: 100 Mbit/s link gave $shaped Gbit/s, unshaped $unshaped (expected <= 0.11 and >= 2x)"
netns_cluster_set_rate 10gbit

# ---- correctness over TCP: 4 ranks on 1, 2 and 4 nodes, bit-identical parameters
. "$SRC/tests/cli/wall_cache.sh"
"$JWM" gen-data --env wall --out "$T/wall.h5" --episodes 12 --steps 45 --seed 3 --quiet > "$T/gen.log" 2>&1 \
  || { echo "FAIL: gen-data: $(cat "$T/gen.log")"; exit 1; }
"$JWM" cache --data "$T/wall.h5" --out "$T/cache.h5" --encoder pyramid --grid 2 --quiet > "$T/cache.log" 2>&1 \
  || { echo "FAIL: cache: $(cat "$T/cache.log")"; exit 1; }
RUN=(--config "$SRC/configs/train/wall_cpu.yaml" --set data.cache="$T/cache.h5" --set predictor.depth=2
     --set optimization.epochs=1 --set optimization.iterations_per_epoch=4 --set optimization.global_batch=8
     --set training.val_every=0 --quiet)
timeout 600 mpirun --oversubscribe -n 4 "$JWM" train "${RUN[@]}" --run-dir "$T/one" > "$T/one.log" 2>&1 \
  || fail "4 ranks on one node: $(tail -3 "$T/one.log")"
printf '%s slots=2\n' "${NC_HOSTS[0]}" "${NC_HOSTS[1]}" > "$T/two_nodes"
netns_cluster_exec 1 timeout 600 mpirun --hostfile "$T/two_nodes" "${NC_MPI_ARGS[@]}" -n 4 "$JWM" train "${RUN[@]}" \
  --run-dir "$T/two" > "$T/two.log" 2>&1 || fail "4 ranks on 2 nodes: $(tail -3 "$T/two.log")"
netns_cluster_exec 1 timeout 600 mpirun --hostfile "$NC_HOSTFILE" "${NC_MPI_ARGS[@]}" -n 4 "$JWM" train "${RUN[@]}" \
  --run-dir "$T/four" > "$T/four.log" 2>&1 || fail "4 ranks on 4 nodes: $(tail -3 "$T/four.log")"
for run in two four; do
  for f in model.safetensors optim.safetensors; do
    if [ -f "$T/one/checkpoints/epoch-0001/$f" ] && cmp -s "$T/one/checkpoints/epoch-0001/$f" "$T/$run/checkpoints/epoch-0001/$f"; then
      ok "$run nodes over TCP: $f bit-identical to one node"
    else
      fail "$run nodes over TCP: $f differs from (or is missing beside) the one-node run"
    fi
  done
done

if [ $fails -ne 0 ]; then echo "$fails failure(s)"; exit 1; fi
echo "all passed"
