#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for trying `dac sweep slurm` and
# for the integration test (dac-cli/tests/slurm_local.rs).
#
#   scripts/slurm-local.sh [start]   install (Debian's slurmctld, slurmd,
#                                    slurm-client, munge) when missing, then
#                                    start munged, slurmctld and slurmd unless
#                                    they run; prints the SLURM_CONF to export
#   scripts/slurm-local.sh stop      stop slurmctld and slurmd, and munged if
#                                    this script started it
#   scripts/slurm-local.sh status    whether they run
#
# Everything lives under $DAC_SLURM_DIR (default /tmp/dac-slurm): slurm.conf,
# state, spool, logs, pid files. /etc/slurm is not touched, so a machine that
# is already a cluster node keeps its own config; the clients find this one
# through SLURM_CONF. The config asks nothing of the kernel: no cgroups
# (proctrack/linuxproc, task/none), no accounting, CPUs as the consumable.
# Ports 16817/16818, so that a system slurmctld on the default ports is left
# alone. Needs root (munged runs as the munge user, slurmd as root).
set -euo pipefail
D="${DAC_SLURM_DIR:-/tmp/dac-slurm}"
CONF="$D/slurm.conf"
HOST="$(hostname -s)"
SUDO=""
if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi

install() {
  local missing=()
  for p in slurmctld slurmd slurm-client munge; do
    dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
  done
  if [ "${#missing[@]}" -gt 0 ]; then
    echo "installing ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
      "${missing[@]}" >/dev/null
  fi
}

alive() { # pid file -> running?
  [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null
}

write_conf() {
  mkdir -p "$D/state" "$D/spool"
  local mem
  mem=$(awk '/MemTotal/ {print int($2 / 1024 / 2)}' /proc/meminfo)
  cat >"$CONF.new" <<EOF
# Written by scripts/slurm-local.sh: a one-node cluster without cgroups.
ClusterName=dac-local
SlurmctldHost=$HOST
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$D/state
SlurmdSpoolDir=$D/spool
SlurmctldPidFile=$D/slurmctld.pid
SlurmdPidFile=$D/slurmd.pid
SlurmctldLogFile=$D/slurmctld.log
SlurmdLogFile=$D/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
MpiDefault=none
ReturnToService=2
MailProg=/bin/true
KillWait=30
MinJobAge=300
NodeName=$HOST CPUs=$(nproc) RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF
  mv "$CONF.new" "$CONF"
}

start() {
  install
  # munge: the system's key (the package creates it), its default socket.
  mkdir -p "$D"
  # Asked by encoding a credential, not by the process list: a killed
  # munged can linger there as a zombie where nothing reaps it.
  if ! munge -n </dev/null >/dev/null 2>&1; then
    $SUDO mkdir -p /run/munge /var/log/munge /var/lib/munge
    $SUDO chown munge:munge /run/munge /var/log/munge /var/lib/munge
    $SUDO runuser -u munge -- /usr/sbin/munged
    touch "$D/munged.started-here"
    for _ in $(seq 1 50); do munge -n </dev/null >/dev/null 2>&1 && break; sleep 0.1; done
  fi
  export SLURM_CONF="$CONF"
  if ! alive "$D/slurmctld.pid"; then
    write_conf
    # -c: a clean state (no jobs of an earlier cluster), -i: ignore state errors.
    $SUDO env SLURM_CONF="$CONF" slurmctld -c -i
  fi
  if ! alive "$D/slurmd.pid"; then
    $SUDO env SLURM_CONF="$CONF" slurmd
  fi
  # Wait for the node to come up (idle or mixed/allocated).
  for _ in $(seq 1 60); do
    state=$(sinfo -h -n "$HOST" -o %t 2>/dev/null || true)
    case "$state" in
      idle* | mix* | alloc*)
        echo "slurm-local: node $HOST is $state; export SLURM_CONF=$CONF"
        return 0
        ;;
    esac
    sleep 1
  done
  echo "slurm-local: the node did not come up within 60 s (state '${state:-none}'); see $D/slurmctld.log and $D/slurmd.log" >&2
  return 1
}

stop() {
  for d in slurmd slurmctld; do
    if alive "$D/$d.pid"; then
      pid=$(cat "$D/$d.pid")
      $SUDO kill "$pid"
      for _ in $(seq 1 30); do kill -0 "$pid" 2>/dev/null || break; sleep 0.5; done
      kill -0 "$pid" 2>/dev/null && $SUDO kill -9 "$pid"
    fi
  done
  # munged only if this script started it (a node's own munged serves others).
  if [ -f "$D/munged.started-here" ]; then
    if [ -f /run/munge/munged.pid ]; then
      pid=$(cat /run/munge/munged.pid)
      $SUDO kill "$pid" 2>/dev/null || true
      for _ in $(seq 1 30); do munge -n </dev/null >/dev/null 2>&1 || break; sleep 0.2; done
    fi
    rm -f "$D/munged.started-here"
    echo "slurm-local: stopped slurmctld, slurmd and munged"
  else
    echo "slurm-local: stopped slurmctld and slurmd (munged was running before; left running)"
  fi
}

status() {
  for d in slurmctld slurmd; do
    if alive "$D/$d.pid"; then echo "$d: running (pid $(cat "$D/$d.pid"))"; else echo "$d: stopped"; fi
  done
}

case "${1:-start}" in
  start) start ;;
  stop) stop ;;
  status) status ;;
  *)
    echo "usage: $0 [start|stop|status]" >&2
    exit 2
    ;;
esac
