#!/usr/bin/env bash
# A single-node Slurm on this machine, for trying scripts/slurm-campaign.sh for real
# (Debian's slurm-wlm and munge; no systemd needed). Not needed on a real cluster.
#
#   bash scripts/slurm-local.sh start    # install (apt) if missing, configure, start munged,
#                                        # slurmctld and slurmd; wait until the node is idle
#   bash scripts/slurm-local.sh status   # sinfo + squeue
#   bash scripts/slurm-local.sh stop     # stop the three daemons (by their pid files)
#
# It writes /etc/slurm/slurm.conf (one node: this host, every core, memory a bit under free,
# partition `debug`), so run it only on a machine that has no Slurm configuration of its own.
set -euo pipefail

host="$(hostname -s)"
conf=/etc/slurm/slurm.conf

install() {
  if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge
  fi
}

configure() {
  if [ -e "$conf" ] && ! grep -q '^# written by smsnav scripts/slurm-local.sh' "$conf"; then
    echo "slurm-local: $conf exists and was not written by this script; refusing to replace it" >&2
    exit 2
  fi
  local mem
  mem=$(( $(free -m | awk '/^Mem:/ {print $2}') * 9 / 10 ))
  mkdir -p /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
  chown munge:munge /run/munge
  cat > "$conf" <<EOF
# written by smsnav scripts/slurm-local.sh: a single-node Slurm for testing job scripts
ClusterName=local
SlurmctldHost=$host
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ReturnToService=2
NodeName=$host CPUs=$(nproc) RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

start() {
  install
  configure
  if ! pgrep -x munged >/dev/null; then
    /usr/sbin/munged --force 2>/dev/null || /usr/sbin/munged --force
  fi
  munge -n | unmunge | grep -q 'STATUS: *Success' || { echo "slurm-local: munge does not work" >&2; exit 1; }
  running /run/slurmctld.pid || /usr/sbin/slurmctld
  running /run/slurmd.pid || /usr/sbin/slurmd
  for _ in $(seq 1 60); do
    if sinfo -h -n "$host" -o '%t' 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
      sinfo
      return 0
    fi
    sleep 1
  done
  echo "slurm-local: node $host not idle after 60 s; see /var/log/slurm/" >&2
  sinfo || true
  exit 1
}

stop() {
  for f in /run/slurmd.pid /run/slurmctld.pid; do
    if running "$f"; then
      kill "$(cat "$f")"
    fi
  done
  pkill -x munged 2>/dev/null || true
  echo "slurm-local: stopped"
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  status) sinfo; squeue ;;
  *) echo "usage: $0 start|status|stop" >&2; exit 2 ;;
esac
