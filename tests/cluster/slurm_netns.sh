# slurm_netns.sh — a multi-node Slurm on the network-namespace cluster (sourced, not run): one slurmctld on node 1
# and one slurmd per node, each inside its node's namespaces (its own hostname and address), one munged for all
# (its socket is a file: every namespace reaches it). Every file (key, socket, config, state, spool, logs, pid
# files) lives under one temporary directory; the daemons listen only on the cluster's subnet.
# Needs tests/cluster/netns_cluster.sh and tests/cli/slurm_cluster.sh (its job helpers) sourced first, and
# netns_cluster_start run.
# defines: slurm_netns_start, slurm_netns_stop, slurm_netns_start_slurmd, and sbatch/squeue/scontrol/scancel/sinfo
#          as functions that run the client on node 1 (so slurm_cluster.sh's helpers talk to this cluster)
#
# SlurmdTimeout=10: a node that stops answering (a power loss) is marked DOWN within ~10 s + one ping interval,
# and its jobs are requeued (JobRequeue=1, the batch script's --requeue). ReturnToService=2: a node that comes
# back registers as usable again. Same plugins as the single-node Slurm (no cgroups).

for _c in sbatch squeue scontrol scancel sinfo; do
  eval "$_c() { netns_cluster_exec 1 env SLURM_CONF=\"\$SLURM_CONF\" $(command -v $_c || echo $_c) \"\$@\"; }"
done

# Nodes share this machine's /tmp, where Slurm's PMIx plugin makes each step's directory under the same name on
# every node (spmix_appdir_<uid>_<job>.<step>): each node gets a directory of its own, $SLURM_T/node/<host>, for its
# spool and TmpFS (each slurmd reads a copy of slurm.conf differing only in TmpFS; DebugFlags=NO_CONF_HASH keeps
# slurmctld from reporting that difference). `reboot` wipes it first, as a reboot clears a node's local disk: a
# requeued job keeps its id, and the PMIx socket a dead step left in the spool would block its step 0 again.
slurm_netns_start_slurmd() {  # slurm_netns_start_slurmd I [reboot]: (re)start node I's slurmd
  local host=${NC_HOSTS[$(($1 - 1))]}
  [ "${2:-}" = reboot ] && rm -rf "$SLURM_T/node/$host"
  mkdir -p "$SLURM_T/node/$host/spool" "$SLURM_T/node/$host/tmp"
  sed "s|^TmpFS=.*|TmpFS=$SLURM_T/node/$host/tmp|" "$SLURM_CONF" > "$SLURM_T/etc/slurm-$host.conf"
  netns_cluster_exec "$1" slurmd -f "$SLURM_T/etc/slurm-$host.conf" \
    || { echo "FAIL: slurmd on node $1 did not start:"; slurm_logs; return 1; }
}

slurm_netns_start() {
  SLURM_T=$1
  local b i
  for b in munged mungekey slurmctld slurmd sbatch squeue scontrol scancel srun; do
    command -v "$b" > /dev/null || { echo "FAIL: '$b' not found: install munge and slurm-wlm (bash scripts/install-deps.sh)"; return 1; }
  done
  mkdir -p "$SLURM_T"/{munge,etc,state,spool,log}
  chmod 755 "$SLURM_T" "$SLURM_T/munge"
  mungekey -c -k "$SLURM_T/munge/munge.key" -b 1024 || { echo "FAIL: mungekey"; return 1; }
  munged --socket="$SLURM_T/munge/munge.socket" --key-file="$SLURM_T/munge/munge.key" \
    --pid-file="$SLURM_T/munge/munged.pid" --log-file="$SLURM_T/munge/munged.log" \
    --seed-file="$SLURM_T/munge/munged.seed" --num-threads=2 \
    || { echo "FAIL: munged did not start:"; cat "$SLURM_T/munge/munged.log"; return 1; }
  local cpus nodes=""
  cpus=$(slurmd -C | head -1 | sed 's/^NodeName=[^ ]* //; s/ UpTime.*//')
  for i in $(seq "$NC_N"); do
    nodes+="NodeName=${NC_HOSTS[$((i - 1))]} NodeAddr=${NC_IPS[$((i - 1))]} $cpus State=UNKNOWN"$'\n'
  done
  cat > "$SLURM_T/etc/slurm.conf" <<EOF
ClusterName=jwmnetns
SlurmctldHost=${NC_HOSTS[0]}(${NC_IPS[0]})
SlurmctldPort=6817
SlurmdPort=6818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SLURM_T/munge/munge.socket
StateSaveLocation=$SLURM_T/state
SlurmdSpoolDir=$SLURM_T/node/%n/spool
SlurmctldPidFile=$SLURM_T/slurmctld.pid
SlurmdPidFile=$SLURM_T/slurmd-%n.pid
SlurmctldLogFile=$SLURM_T/log/slurmctld.log
SlurmdLogFile=$SLURM_T/log/slurmd-%n.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SwitchType=switch/none
MpiDefault=none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
JobRequeue=1
KillWait=30
MinJobAge=600
InactiveLimit=0
SlurmdTimeout=10
SlurmctldTimeout=30
MessageTimeout=5
TmpFS=/tmp
DebugFlags=NO_CONF_HASH
$nodes
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
  export SLURM_CONF="$SLURM_T/etc/slurm.conf"
  netns_cluster_exec 1 slurmctld -f "$SLURM_CONF" || { echo "FAIL: slurmctld did not start:"; slurm_logs; return 1; }
  for i in $(seq "$NC_N"); do slurm_netns_start_slurmd "$i" || return 1; done
  for i in $(seq 60); do
    if [ "$(sinfo -h -o '%T %D' 2> /dev/null)" = "idle $NC_N" ]; then
      echo "slurm: $NC_N-node cluster up ($(sinfo -h -o '%N, %c CPUs each'), $SLURM_T)"
      return 0
    fi
    sleep 1
  done
  echo "FAIL: the nodes never became idle: $(sinfo 2>&1)"; slurm_logs
  return 1
}

slurm_netns_stop() {
  [ -n "${SLURM_T:-}" ] && [ -f "$SLURM_T/etc/slurm.conf" ] || return 0
  if [ -f "$SLURM_T/slurmctld.pid" ]; then
    scancel --full --quiet --user=root 2> /dev/null
    local i
    for i in $(seq 40); do
      [ -z "$(squeue -h -o %i 2> /dev/null)" ] && break
      sleep 1
    done
  fi
  local f
  for f in "$SLURM_T"/slurmd-*.pid; do slurm_kill_pidfile "$f"; done
  slurm_kill_pidfile "$SLURM_T/slurmctld.pid"
  slurm_kill_pidfile "$SLURM_T/munge/munged.pid"
}
