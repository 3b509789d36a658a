#!/usr/bin/env bash
# netns_cluster.sh — a cluster of N "nodes" on one machine (root): each node a network namespace plus a UTS namespace
# (its own hostname), joined by veth pairs to a bridge in a namespace of its own, on a private /24 that exists only
# inside these namespaces (the machine's own namespace gets no address, route or interface: nothing leaves it).
# Each link is shaped with tbf in both directions (node -> bridge on the node's eth0, bridge -> node on the bridge
# port). mpirun launches across the nodes through a launch agent (-mca plm_rsh_agent) that runs the remote command
# inside the node's namespaces, with the TCP BTL and the out-of-band channel restricted to the cluster's subnet.
#
# Sourced by the cluster tests:  . tests/cluster/netns_cluster.sh
#   netns_cluster_start DIR N RATE   RATE: 1gbit | 10gbit | 25gbit | unshaped (any tc rate: 500mbit, 2.5gbit, ...)
#                                    returns 77 (the caller's skip code) with a SKIP line naming what is missing
#                                    only when namespaces cannot be made here (not root, no ip/tc/nsenter/unshare,
#                                    namespace creation refused); any other failure is an error (return 1)
#   netns_cluster_stop               kill what runs on the nodes, delete the namespaces (by their own names and
#                                    pids); the tests set it as their exit trap, so it also runs when they fail
#   netns_cluster_exec I CMD...      run CMD on node I (1-based) inside its namespaces
#   netns_cluster_mpirun ARGS...     mpirun on node 1 across every node (hostfile NC_DIR/hostfile, NC_SLOTS per node)
#   netns_cluster_kill_node I        power loss of node I: link down, then kill -9 every process on it at once
#   netns_cluster_boot_node I        its link up again (the node came back)
#   netns_cluster_set_rate RATE      reshape every link
# Sets NC_DIR, NC_ID (the name prefix), NC_N, NC_HOSTS (node hostnames), NC_SUBNET, NC_IPS, NC_HOSTFILE (every
# node, NC_SLOTS slots each) and NC_MPI_ARGS (the mpirun options of the cluster, without a hostfile; with -x for
# OMP_NUM_THREADS and OMP_WAIT_POLICY when they are set).
#
# Run it to rehearse a multi-node launch by hand (docs/training.md, "Across nodes"):
#   bash tests/cluster/netns_cluster.sh up DIR N RATE    # prints the mpirun line to use; leaves the cluster up
#   bash tests/cluster/netns_cluster.sh down DIR         # tears it down
#
# Names: every namespace is <id>-br / <id>-n<i> with id "jwmc" + 5 random hex digits (checked unused), so
# concurrent clusters never share a name; inside each namespace the interfaces are eth0 (node side) and p<i>
# (bridge side). The subnet is 10.213.77.0/24 in every cluster: each cluster's bridge namespace is its own
# layer-2 segment, so two clusters with the same addresses cannot reach each other.

NC_DIR="" NC_HOSTFILE="" NC_ID="" NC_N=0 NC_SUBNET=10.213.77 NC_HOSTS=() NC_IPS=() NC_MPI_ARGS=() NC_SLOTS=${NC_SLOTS:-2}

# Note [Lost node]: a node that loses power sends nothing — no FIN, no RST — so its peers learn of it only from a
# timeout. Open MPI's launcher (mpirun <-> the orted of each node, its out-of-band TCP channel) enables TCP
# keepalive on that channel, by default after 300 s idle and 9 probes 20 s apart: 8 min before mpirun declares the
# node lost. The cluster sets 5 s idle, 3 probes 2 s apart: a dead node is declared lost <= 11 s after its last
# packet, and mpirun then ends the job naming it ("lost communication with a remote daemon ... on node <host>").
# The MPI ranks themselves never notice (a collective waits for the dead peer forever); mpirun kills them.
NC_KEEPALIVE_IDLE=${NC_KEEPALIVE_IDLE:-5} NC_KEEPALIVE_INTVL=${NC_KEEPALIVE_INTVL:-2} NC_KEEPALIVE_PROBES=${NC_KEEPALIVE_PROBES:-3}

_nc_ns() { echo "$NC_ID-n$1"; }

# The tbf qdisc for one interface: RATE as tc understands it; burst >= one GSO super-packet (veth hands tbf up to
# 64 KiB at once; a smaller bucket would drop every one of them) and >= 1 ms at the rate, so the
# shaper is a rate limit, not a packet-size limit; queueing up to 20 ms of data before dropping.
_nc_shape() {
  local ns=$1 dev=$2 rate=$3
  ip netns exec "$ns" tc qdisc del dev "$dev" root 2> /dev/null || true  # none yet: fine (also under set -e)
  [ "$rate" = unshaped ] && return 0
  local bps
  bps=$(/usr/bin/python3 -c "
import re, sys
m = re.fullmatch(r'([0-9.]+)([kmg]?)bit', sys.argv[1].lower())
if not m: sys.exit(1)
print(int(float(m.group(1)) * {'': 1, 'k': 1e3, 'm': 1e6, 'g': 1e9}[m.group(2)]))" "$rate") \
    || { echo "FAIL: netns_cluster: link rate '$rate': expected <number>[k|m|g]bit or unshaped"; return 1; }
  local burst=$((bps / 8 / 1000)) limit=$((bps / 8 / 50))
  [ $burst -lt 262144 ] && burst=262144
  [ $limit -lt $((4 * burst)) ] && limit=$((4 * burst))
  ip netns exec "$ns" tc qdisc add dev "$dev" root tbf rate "$rate" burst "$burst" limit "$limit" \
    || { echo "FAIL: netns_cluster: tc tbf on $ns/$dev at $rate"; return 1; }
}

netns_cluster_set_rate() {
  local rate=$1 i
  for i in $(seq "$NC_N"); do
    _nc_shape "$(_nc_ns "$i")" eth0 "$rate" || return 1
    _nc_shape "$NC_ID-br" "p$i" "$rate" || return 1
  done
  NC_RATE=$rate
}

netns_cluster_start() {
  NC_DIR=$1 NC_N=$2
  local rate=$3 b i
  for b in ip tc nsenter unshare mpirun; do
    command -v "$b" > /dev/null || { echo "SKIP: the cluster test needs '$b' (iproute2, util-linux, openmpi-bin)"; return 77; }
  done
  if [ "$(id -u)" -ne 0 ]; then echo "SKIP: the cluster test needs root (network namespaces, veth, tc)"; return 77; fi
  [ "$NC_N" -ge 1 ] && [ "$NC_N" -le 64 ] || { echo "FAIL: netns_cluster: $NC_N nodes: expected 1..64"; return 1; }
  mkdir -p "$NC_DIR" || return 1
  NC_DIR=$(cd "$NC_DIR" && pwd)
  for i in $(seq 20); do
    NC_ID=jwmc$(od -An -N3 -tx1 /dev/urandom | tr -d ' \n' | cut -c1-5)
    [ -e "/run/netns/$NC_ID-br" ] || break
  done
  echo "$NC_ID" > "$NC_DIR/id"
  if ! ip netns add "$NC_ID-br" 2> "$NC_DIR/netns.err"; then
    echo "SKIP: network namespaces cannot be made here: $(head -1 "$NC_DIR/netns.err")"
    NC_ID=""
    return 77
  fi
  ip -n "$NC_ID-br" link set lo up
  ip -n "$NC_ID-br" link add br0 type bridge || { echo "FAIL: netns_cluster: no bridge device"; return 1; }
  ip -n "$NC_ID-br" link set br0 up
  NC_HOSTS=() NC_IPS=()
  : > "$NC_DIR/hostfile"
  for i in $(seq "$NC_N"); do
    local ns host ip
    ns=$(_nc_ns "$i") host="$NC_ID-n$i" ip="$NC_SUBNET.$((10 + i))"
    ip netns add "$ns" || { echo "FAIL: netns_cluster: ip netns add $ns"; return 1; }
    ip -n "$ns" link set lo up
    ip -n "$ns" link add eth0 type veth peer name "p$i" netns "$NC_ID-br" \
      || { echo "FAIL: netns_cluster: veth pair for node $i"; return 1; }
    ip -n "$NC_ID-br" link set "p$i" master br0
    ip -n "$NC_ID-br" link set "p$i" up
    ip -n "$ns" addr add "$ip/24" dev eth0
    ip -n "$ns" link set eth0 up
    # The node's hostname lives in a UTS namespace held open by one sleeping process (its pid file names it);
    # Open MPI names session directories and nodes by gethostname(), so nodes must differ in it.
    ip netns exec "$ns" unshare --uts /bin/sh -c "hostname '$host' && exec sleep 1000000" &
    echo $! > "$NC_DIR/uts-$i.pid"
    disown $!  # no "Killed" job report from the shell at teardown
    NC_HOSTS+=("$host") NC_IPS+=("$ip")
    echo "$i $host $ip $ns" >> "$NC_DIR/nodes"
    echo "$host slots=$NC_SLOTS" >> "$NC_DIR/hostfile"
  done
  for i in $(seq "$NC_N"); do  # the hostname is set once the sleeper runs
    local k
    for k in $(seq 50); do
      [ "$(netns_cluster_exec "$i" hostname 2> /dev/null)" = "$NC_ID-n$i" ] && break
      sleep 0.1
    done
    [ "$(netns_cluster_exec "$i" hostname)" = "$NC_ID-n$i" ] || { echo "FAIL: netns_cluster: node $i has no hostname"; return 1; }
  done
  netns_cluster_set_rate "$rate" || return 1
  _nc_write_agent
  NC_HOSTFILE=$NC_DIR/hostfile
  # --bind-to none: every node's daemon binds its own first rank to "its" core 0, and all nodes share this machine's
  # cores, so by default every node's rank 0 lands on the same physical core (measured: forward 2x slower over TCP
  # than on one node with no communication in it); unbound, the kernel spreads the ranks as on one node.
  NC_MPI_ARGS=(--bind-to none --mca plm_rsh_agent "$NC_DIR/agent" --mca pml ob1 --mca btl tcp,self
               --mca btl_tcp_if_include "$NC_SUBNET.0/24" --mca oob_tcp_if_include "$NC_SUBNET.0/24"
               --mca oob_tcp_keepalive_time "$NC_KEEPALIVE_IDLE" --mca oob_tcp_keepalive_intvl "$NC_KEEPALIVE_INTVL"
               --mca oob_tcp_keepalive_probes "$NC_KEEPALIVE_PROBES")
  # Ranks on other nodes get the environment of their node's daemon, not mpirun's (the agent starts it clean, as
  # ssh would): forward the OpenMP settings, or they run one thread per core with spinning waits.
  local v
  for v in OMP_NUM_THREADS OMP_WAIT_POLICY; do
    if [ -n "${!v:-}" ]; then NC_MPI_ARGS+=(-x "$v"); fi
  done
  echo "netns_cluster: $NC_N nodes (${NC_HOSTS[*]}) on $NC_SUBNET.0/24, links $rate, $NC_DIR (id $NC_ID)"
}

# The launch agent mpirun calls as `agent [options] <host> <command...>` (like ssh): it starts the command on that
# node with an environment as clean as a fresh ssh login's (nothing of mpirun's own environment leaks) and
# returns at once with status 0, as a launcher that daemonizes the remote orted does.
_nc_write_agent() {
  cat > "$NC_DIR/agent" <<EOF
#!/bin/sh
# launch agent of netns cluster $NC_ID (tests/cluster/netns_cluster.sh): agent [ssh options] <host> <command...>
while [ \$# -gt 0 ]; do case "\$1" in -*) shift ;; *) break ;; esac; done
host=\$1; shift
line=\$(awk -v h="\$host" '\$2 == h || \$3 == h' "$NC_DIR/nodes")
[ -n "\$line" ] || { echo "netns_cluster agent: unknown node '\$host' (expected one of: \$(awk '{printf "%s ", \$2}' "$NC_DIR/nodes"))" >&2; exit 255; }
set -- "\$@"
i=\${line%% *}
pid=\$(cat "$NC_DIR/uts-\$i.pid")
# Detached (a session of its own, not a child of mpirun's process tree for long): on a real cluster nothing on the
# launching node sees a remote process die; only the network tells (Note [Lost node]). stdout/stderr stay mpirun's.
setsid nsenter --net="/run/netns/$NC_ID-n\$i" --uts="/proc/\$pid/ns/uts" -- \\
  env -i PATH="\$PATH" HOME="\${HOME:-/root}" LANG=C.UTF-8 /bin/sh -c "\$*" < /dev/null &
EOF
  chmod +x "$NC_DIR/agent"
}

netns_cluster_exec() {
  local i=$1
  shift
  nsenter --net="/run/netns/$(_nc_ns "$i")" --uts="/proc/$(cat "$NC_DIR/uts-$i.pid")/ns/uts" -- "$@"
}

netns_cluster_mpirun() { netns_cluster_exec 1 mpirun --hostfile "$NC_HOSTFILE" "${NC_MPI_ARGS[@]}" "$@"; }

# Power loss of node I: its link goes down first, so nothing it would send while dying (the FIN or RST of its
# sockets) reaches the others, then every process of the node except the sleeper holding its hostname (the
# node's "hardware") is killed at once. Prints how many processes were killed. netns_cluster_boot_node I
# brings the link back (the node rebooted).
netns_cluster_boot_node() { ip -n "$(_nc_ns "$1")" link set eth0 up; }
netns_cluster_kill_node() {
  local i=$1 keep pids
  ip -n "$(_nc_ns "$i")" link set eth0 down
  keep=$(cat "$NC_DIR/uts-$i.pid")
  pids=$(ip netns pids "$(_nc_ns "$i")" | grep -vx "$keep" | grep -vx "$$" || true)
  if [ -n "$pids" ]; then kill -KILL $pids 2> /dev/null || true; fi
  echo "$pids" | grep -c . || true
}

# Safe under `set -e` (bench_cluster.sh): no command here may fail the caller's exit trap half-way.
netns_cluster_stop() {
  [ -n "$NC_DIR" ] && [ -f "$NC_DIR/id" ] || return 0
  NC_ID=$(cat "$NC_DIR/id")
  [ -n "$NC_ID" ] || return 0
  local ns pids f all
  all=$(ip netns list 2> /dev/null | awk '{print $1}' | grep -E "^$NC_ID-(br|n[0-9]+)\$" || true)
  for ns in $all; do
    pids=$(ip netns pids "$ns" 2> /dev/null || true)
    if [ -n "$pids" ]; then kill -KILL $pids 2> /dev/null || true; fi
  done
  for f in "$NC_DIR"/uts-*.pid; do
    if [ -f "$f" ]; then kill -KILL "$(cat "$f")" 2> /dev/null || true; fi
  done
  sleep 0.2
  for ns in $all; do ip netns del "$ns" 2> /dev/null || true; done
  rm -f "$NC_DIR/id"
}

# Standalone: up / down.
if [ "${BASH_SOURCE[0]}" = "$0" ]; then
  set -u
  case "${1:-}" in
    up)
      [ $# = 4 ] || { echo "usage: $0 up DIR NODES RATE   (RATE: 1gbit, 10gbit, 25gbit or unshaped)" >&2; exit 2; }
      netns_cluster_start "$2" "$3" "$4"
      rc=$?
      [ $rc = 0 ] || { netns_cluster_stop; exit $rc; }
      echo "launch from node 1 (its namespaces), e.g.:"
      echo "  nsenter --net=/run/netns/$NC_ID-n1 --uts=/proc/$(cat "$NC_DIR/uts-1.pid")/ns/uts -- \\"
      echo "    mpirun --hostfile $NC_HOSTFILE ${NC_MPI_ARGS[*]} -n $((NC_N * NC_SLOTS)) build/tools/jwm train ..."
      echo "tear down: bash $0 down $NC_DIR"
      ;;
    down)
      [ $# = 2 ] || { echo "usage: $0 down DIR" >&2; exit 2; }
      NC_DIR=$(cd "$2" && pwd) && netns_cluster_stop
      ;;
    *) echo "usage: $0 up DIR NODES RATE | down DIR" >&2; exit 2 ;;
  esac
fi
