#!/usr/bin/env bash
# bench_cluster.sh — `jwm bench train` across network-namespace nodes (tests/cluster/netns_cluster.sh): one rank per
# node, MPI over TCP on tbf-shaped links, against the same ranks on one node over shared memory.
#   bash scripts/bench_cluster.sh [--ranks "2 4"] [--rates "1gbit 10gbit 25gbit unshaped"] [--cases "cpu paper"]
#                                 [--progress "calls thread"] [--iters 1] [--batch-cpu 8] [--batch-paper 1]
#                                 [--out bench_cluster.jsonl]
# Per rate it first measures the link with `jwm bench comm` (node 1 <-> node 2: 8 B latency, 8 MiB rate). Per
# (case, ranks, progress) it runs the bench worker once on one node (`mpirun --oversubscribe`, shared memory) and
# once per rate across the nodes, and appends one JSON object per run to --out: the worker's figures (step split,
# blocking all-reduce, exposed communication, hidden fraction beyond the rank skew, ...) plus transport, nodes,
# link_rate and network_efficiency = step on one node / step across nodes (1.0 for the one-node rows). Every rank
# of every node runs on this machine's cores, so compute is shared exactly as on one node: the ratio isolates the
# network. Root only (namespaces). Keep runs short on a shared machine; say the load the figures were taken under.
set -euo pipefail
cd "$(dirname "$0")/.."
SRC=$PWD
JWM=${JWM:-$SRC/build/tools/jwm}
ranks="2 4" rates="1gbit 10gbit 25gbit unshaped" cases="cpu paper" progress="calls thread"
iters=1 batch_cpu=8 batch_paper=1 out=bench_cluster.jsonl
while [ $# -gt 0 ]; do
  case "$1" in
    --ranks) ranks=$2 ;; --rates) rates=$2 ;; --cases) cases=$2 ;; --progress) progress=$2 ;;
    --iters) iters=$2 ;; --batch-cpu) batch_cpu=$2 ;; --batch-paper) batch_paper=$2 ;; --out) out=$2 ;;
    *) echo "bench_cluster.sh: unknown option '$1'" >&2; exit 2 ;;
  esac
  shift 2
done
[ -x "$JWM" ] || { echo "bench_cluster.sh: error: jwm binary '$JWM' not found: build first or set JWM" >&2; exit 2; }
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 OMP_WAIT_POLICY=passive
. "$SRC/tests/cluster/netns_cluster.sh"
maxr=0
for r in $ranks; do [ "$r" -gt $maxr ] && maxr=$r; done
work=$(mktemp -d /tmp/jwm_bench_cluster.XXXXXX)
trap 'netns_cluster_stop; rm -rf "$work"' EXIT
trap 'exit 143' TERM INT HUP
NC_SLOTS=1
netns_cluster_start "$work/c" "$maxr" unshaped
: > "$out.tmp"
load() { cut -d' ' -f1 /proc/loadavg; }

for rate in $rates; do
  netns_cluster_set_rate "$rate"
  netns_cluster_exec 1 mpirun --hostfile "$NC_HOSTFILE" "${NC_MPI_ARGS[@]}" -n 2 "$JWM" bench comm --sizes 8,8M \
    --iters 20 --json 2> "$work/pp.err" | /usr/bin/python3 -c "
import json, sys
rows = [json.loads(l) for l in sys.stdin if l.startswith('{')]
print(json.dumps({'kind': 'link', 'link_rate': sys.argv[1], 'latency_us': rows[0]['latency_us'],
                  'rate_gbit_s': rows[1]['rate_gbit_s'], 'load': float(sys.argv[2])}))" "$rate" "$(load)" | tee -a "$out.tmp"
done

worker() {  # worker CASE BATCH PROGRESS -> the worker's JSON line on stdout
  echo "bench train --worker --worker-case $1 --iters $iters --batch $2 --progress $3"
}
for cs in $cases; do
  batch=$batch_cpu
  [ "$cs" = paper ] && batch=$batch_paper
  for r in $ranks; do
    head -n "$r" "$NC_HOSTFILE" > "$work/hosts$r"
    for pm in $progress; do
      shm=$(mpirun --oversubscribe --bind-to none -n "$r" "$JWM" $(worker "$cs" "$batch" "$pm") 2> "$work/err" | grep '^{') \
        || { echo "bench_cluster.sh: one-node run ($cs, $r ranks, $pm) failed: $(tail -3 "$work/err")" >&2; exit 1; }
      echo "$shm" | /usr/bin/python3 -c "
import json, sys
j = json.loads(sys.stdin.read()); j.update(kind='train', transport='shm', nodes=1, link_rate=None, network_efficiency=1.0, load=float(sys.argv[1]))
print(json.dumps(j))" "$(load)" | tee -a "$out.tmp"
      for rate in $rates; do
        netns_cluster_set_rate "$rate"
        tcp=$(netns_cluster_exec 1 mpirun --hostfile "$work/hosts$r" "${NC_MPI_ARGS[@]}" -n "$r" "$JWM" \
              $(worker "$cs" "$batch" "$pm") 2> "$work/err" | grep '^{') \
          || { echo "bench_cluster.sh: cluster run ($cs, $r nodes, $rate, $pm) failed: $(tail -3 "$work/err")" >&2; exit 1; }
        printf '%s\n%s\n' "$shm" "$tcp" | /usr/bin/python3 -c "
import json, sys
shm, j = (json.loads(l) for l in sys.stdin)
j.update(kind='train', transport='tcp', nodes=j['ranks'], link_rate=sys.argv[1],
         network_efficiency=shm['step_ms'] / j['step_ms'], load=float(sys.argv[2]))
print(json.dumps(j))" "$rate" "$(load)" | tee -a "$out.tmp"
      done
    done
  done
done
mv "$out.tmp" "$out"
echo "bench_cluster.sh: $(grep -c . "$out") rows in $out" >&2
