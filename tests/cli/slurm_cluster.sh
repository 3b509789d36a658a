# slurm_cluster.sh — a throwaway single-node Slurm for the tests (sourced, not run): munged, slurmctld and slurmd
# from Debian's munge and slurm-wlm, as root, with every file (key, socket, config, state, spool, logs, pid files)
# under one temporary directory and free ports, so it touches nothing of a system Slurm.
# defines: slurm_cluster_start, slurm_cluster_stop, slurm_submit, slurm_job_field, slurm_wait_state, slurm_logs,
#          slurm_release_requeued
#
# proctrack/linuxproc + task/none: no cgroups needed (containers and gVisor sandboxes have none to delegate).
# KillWait=30: a job being requeued or cancelled gets SIGTERM and 30 s before SIGKILL (what the trainer needs to
# finish its step and checkpoint). MinJobAge=600 keeps finished jobs queryable by scontrol (no accounting daemon).
# slurm_cluster_start returns 77 (the caller's skip code) only when the daemons cannot run here at all (not root);
# a missing binary or a daemon that fails to come up is an error with its log printed.

SLURM_T=""  # cluster directory, set by slurm_cluster_start

# slurm_cluster_start DIR: start the daemons; exports SLURM_CONF for every client command (and the jobs).
slurm_cluster_start() {
  SLURM_T=$1
  local b
  for b in munged mungekey slurmctld slurmd sbatch squeue scontrol scancel srun; do
    command -v "$b" > /dev/null || { echo "FAIL: '$b' not found: install munge and slurm-wlm (bash scripts/install-deps.sh)"; return 1; }
  done
  if [ "$(id -u)" -ne 0 ]; then
    echo "SKIP: the Slurm test needs root (slurmd launches jobs as the submitting user; munged and slurmd as root)"
    return 77
  fi
  mkdir -p "$SLURM_T"/{munge,etc,state,spool,log}
  chmod 755 "$SLURM_T" "$SLURM_T/munge"  # munged insists that its socket directory be reachable by everyone
  mungekey -c -k "$SLURM_T/munge/munge.key" -b 1024 || { echo "FAIL: mungekey"; return 1; }
  if ! munged --socket="$SLURM_T/munge/munge.socket" --key-file="$SLURM_T/munge/munge.key" \
       --pid-file="$SLURM_T/munge/munged.pid" --log-file="$SLURM_T/munge/munged.log" \
       --seed-file="$SLURM_T/munge/munged.seed" --num-threads=2; then
    echo "FAIL: munged did not start:"; cat "$SLURM_T/munge/munged.log"; return 1
  fi
  local ports node
  ports=$(/usr/bin/python3 -c "
import socket
ss = [socket.socket() for _ in range(2)]
for s in ss: s.bind(('127.0.0.1', 0))
print(*[s.getsockname()[1] for s in ss])") || { echo "FAIL: no free ports"; return 1; }
  set -- $ports
  node=$(slurmd -C | head -1)  # "NodeName=<host> CPUs=... RealMemory=..." as slurmd will see this machine
  cat > "$SLURM_T/etc/slurm.conf" <<EOF
ClusterName=jwmtest
SlurmctldHost=$(hostname -s)
SlurmctldPort=$1
SlurmdPort=$2
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SLURM_T/munge/munge.socket
StateSaveLocation=$SLURM_T/state
SlurmdSpoolDir=$SLURM_T/spool
SlurmctldPidFile=$SLURM_T/slurmctld.pid
SlurmdPidFile=$SLURM_T/slurmd.pid
SlurmctldLogFile=$SLURM_T/log/slurmctld.log
SlurmdLogFile=$SLURM_T/log/slurmd.log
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
$node State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
  export SLURM_CONF="$SLURM_T/etc/slurm.conf"
  slurmctld -f "$SLURM_CONF" || { echo "FAIL: slurmctld did not start:"; slurm_logs; return 1; }
  slurmd -f "$SLURM_CONF" || { echo "FAIL: slurmd did not start:"; slurm_logs; return 1; }
  local i
  for i in $(seq 60); do
    if sinfo -h -o "%T" 2> /dev/null | grep -qx idle; then
      echo "slurm: single-node cluster up ($(sinfo -h -o '%N %c CPUs'), ports $1/$2, $SLURM_T)"
      return 0
    fi
    sleep 1
  done
  echo "FAIL: the node never became idle:"; sinfo; slurm_logs
  return 1
}

slurm_logs() {
  local f
  for f in "$SLURM_T"/log/*.log "$SLURM_T"/munge/munged.log; do
    [ -f "$f" ] && { echo "== $f"; tail -n 30 "$f"; }
  done
}

# Kill one daemon by the pid in its pid file: TERM, then KILL after 20 s.
slurm_kill_pidfile() {
  local f=$1 pid i
  [ -f "$f" ] || return 0
  pid=$(cat "$f")
  [ -n "$pid" ] && kill -0 "$pid" 2> /dev/null || return 0
  kill -TERM "$pid" 2> /dev/null
  for i in $(seq 40); do kill -0 "$pid" 2> /dev/null || return 0; sleep 0.5; done
  kill -KILL "$pid" 2> /dev/null
}

# Cancel what is left, let the job steps end, then stop the daemons by pid (slurmd, slurmctld, munged).
slurm_cluster_stop() {
  [ -n "$SLURM_T" ] && [ -f "$SLURM_T/etc/slurm.conf" ] || return 0
  if [ -f "$SLURM_T/slurmctld.pid" ]; then
    scancel --full --quiet --user=root 2> /dev/null
    local i
    for i in $(seq 60); do
      [ -z "$(squeue -h -o %i 2> /dev/null)" ] && break
      sleep 1
    done
  fi
  slurm_kill_pidfile "$SLURM_T/slurmd.pid"
  slurm_kill_pidfile "$SLURM_T/slurmctld.pid"
  slurm_kill_pidfile "$SLURM_T/munge/munged.pid"
}

# slurm_submit ARGS...: sbatch --parsable; prints the job id.
slurm_submit() { sbatch --parsable "$@"; }

# slurm_job_field JOB KEY: a field of `scontrol show job` (e.g. JobState, Restarts, ExitCode, Reason).
slurm_job_field() {
  scontrol show job -o "$1" 2> /dev/null | tr ' ' '\n' | sed -n "s/^$2=//p" | head -1
}

# slurm_wait_state JOB TIMEOUT_S STATE...: wait until the job is in one of STATEs (or any terminal state);
# prints the state reached ("TIMEOUT_WAITING" if none within the time).
slurm_wait_state() {
  local job=$1 timeout=$2 s i
  shift 2
  for i in $(seq "$timeout"); do
    s=$(slurm_job_field "$job" JobState)
    for want in "$@" COMPLETED FAILED CANCELLED TIMEOUT NODE_FAIL OUT_OF_MEMORY BOOT_FAIL DEADLINE; do
      [ "$s" = "$want" ] && { echo "$s"; return 0; }
    done
    sleep 1
  done
  echo TIMEOUT_WAITING
}

# slurm_release_requeued JOB: start a requeued (PENDING) job now instead of after Slurm's hold (BeginTime = requeue
# + AuthInfo cred_expire, 120 s by default). Not within the second of the requeue, though: slurmd refuses a
# launch whose credential is not newer, in whole seconds, than the revocation of the job's previous run ("Job
# credential revoked", the job is then killed as non-startable) — a race a self-requeueing batch script hits.
slurm_release_requeued() {
  sleep 2
  scontrol update jobid="$1" StartTime=now
}
