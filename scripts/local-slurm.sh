#!/usr/bin/env bash
# A single-node SLURM cluster on this machine, from Debian's packages, to run the workflow's
# cluster path for real (./reproduce.sh --profile smoke --cluster slurm).
#
#   scripts/local-slurm.sh install   apt-get install Debian's slurmctld, slurmd, munge, slurm-client
#   scripts/local-slurm.sh up        write the config, start munged, slurmctld, slurmd; wait for the node
#   scripts/local-slurm.sh down      cancel its jobs, stop the daemons (the state directory stays)
#   scripts/local-slurm.sh status    the daemons and sinfo; exit 0 when up, 3 when down
#
# Every verb is safe to rerun: up when up checks and returns, down when down says so.
# Root only (slurmd and munged run as root). No systemd needed: the daemons are started
# directly, each with its own pid file, and stopped by those pids.
#
# What it sets up: one node 'localhost' (NodeAddr 127.0.0.1) with this machine's CPUs
# (nproc) and its memory less 1 GiB, one partition 'standard' (the name the slurm workflow
# profile asks for), no accounting database. Everything but the client config lives under
# $PROGAL_SLURM_STATE (default /var/lib/progal-slurm): munge key and socket, spool, state,
# logs, pid files, and jobcomp.txt (one line per finished job). The client config is
# /etc/slurm/slurm.conf, where sbatch/squeue/sinfo look for it; the script writes it only
# when it is absent or its own (first line '# progal local-slurm'), never over a site's.
set -euo pipefail

STATE=${PROGAL_SLURM_STATE:-/var/lib/progal-slurm}
CONF=/etc/slurm/slurm.conf
MARK="# progal local-slurm"
NODE=localhost
PARTITION=standard
PACKAGES=(slurmctld slurmd munge slurm-client)
BINARIES=(slurmctld slurmd munged mungekey sinfo sbatch squeue scontrol scancel srun)

say() { printf '[local-slurm] %s\n' "$*" >&2; }
die() { printf '[local-slurm] error: %s\n' "$*" >&2; exit 1; }

need_root() {
  [ "$(id -u)" -eq 0 ] || die "run as root: slurmd and munged need it"
}

missing_binaries() {
  local b out=()
  for b in "${BINARIES[@]}"; do
    command -v "$b" >/dev/null 2>&1 || [ -x "/usr/sbin/$b" ] || out+=("$b")
  done
  echo "${out[*]:-}"
}

need_packages() {
  local miss; miss=$(missing_binaries)
  [ -z "$miss" ] || die "not installed: $miss; run: scripts/local-slurm.sh install (or: apt-get install -y ${PACKAGES[*]})"
}

pid_alive() {  # pid_alive FILE NAME: the pid in FILE runs a process called NAME
  local file=$1 name=$2 pid
  [ -f "$file" ] || return 1
  pid=$(cat "$file" 2>/dev/null) || return 1
  [ -n "$pid" ] && [ -d "/proc/$pid" ] || return 1
  [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = "$name" ]
}

stop_pid() {  # stop_pid FILE NAME: TERM, wait up to 20 s, then KILL
  local file=$1 name=$2 pid i
  if ! pid_alive "$file" "$name"; then rm -f "$file"; return 0; fi
  pid=$(cat "$file")
  say "stopping $name (pid $pid)"
  kill -TERM "$pid" 2>/dev/null || true
  for i in $(seq 1 40); do
    [ -d "/proc/$pid" ] || break
    sleep 0.5
  done
  if [ -d "/proc/$pid" ]; then
    say "$name did not stop in 20 s; killing it"
    kill -KILL "$pid" 2>/dev/null || true
  fi
  rm -f "$file"
}

write_config() {
  local cpus mem_mb tmp
  cpus=$(nproc)
  mem_mb=$(awk '/^MemTotal:/ {printf "%d", $2 / 1024 - 1024}' /proc/meminfo)
  [ "$mem_mb" -gt 1024 ] || mem_mb=1024
  tmp=$(mktemp)
  cat > "$tmp" <<CONF
$MARK: written by scripts/local-slurm.sh; rerun 'up' to rewrite, never edit by hand.
# One node on loopback: this machine's $cpus CPUs and ${mem_mb} MB (its memory less 1 GiB).
ClusterName=progal-local
SlurmctldHost=$NODE(127.0.0.1)
SlurmctldPort=6817
SlurmdPort=6818
# Bind slurmctld, slurmd and srun to the configured address (127.0.0.1), not INADDR_ANY:
# loopback only.
CommunicationParameters=NoInAddrAny,NoCtldInAddrAny
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$STATE/munge/munge.socket
StateSaveLocation=$STATE/ctld
SlurmdSpoolDir=$STATE/spool
SlurmctldPidFile=$STATE/run/slurmctld.pid
SlurmdPidFile=$STATE/run/slurmd.pid
SlurmctldLogFile=$STATE/log/slurmctld.log
SlurmdLogFile=$STATE/log/slurmd.log
# Containers and VMs without systemd often lack a delegated cgroup tree, and the cgroup
# plugins then refuse to start slurmd: track a job's processes through /proc (linuxproc)
# and bind no tasks to cores (task/none). Nothing enforces memory limits, so --mem is a
# scheduling quantity here, not a cap.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
# No slurmdbd: sacct has nothing to read. The slurm workflow profile polls job states with
# squeue, which sees finished jobs for MinJobAge seconds (an hour: longer than a smoke run).
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$STATE/log/jobcomp.txt
MinJobAge=3600
# Cores and memory are both consumable, so two 1-CPU jobs share the node.
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
SchedulerType=sched/backfill
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
SlurmctldTimeout=30
SlurmdTimeout=60
InactiveLimit=0
KillWait=10
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem_mb State=UNKNOWN
PartitionName=$PARTITION Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
CONF
  if [ -f "$CONF" ] && ! head -n1 "$CONF" | grep -qF "$MARK"; then
    rm -f "$tmp"
    die "$CONF exists and is not this script's: not overwriting a site's SLURM config"
  fi
  mkdir -p "$(dirname "$CONF")"
  if [ -f "$CONF" ] && cmp -s "$tmp" "$CONF"; then
    rm -f "$tmp"; return 1   # unchanged
  fi
  install -m 0644 "$tmp" "$CONF"
  rm -f "$tmp"
  say "wrote $CONF ($cpus CPUs, ${mem_mb} MB)"
  return 0
}

munge_ok() {
  pid_alive "$STATE/run/munged.pid" munged &&
    munge -n -S "$STATE/munge/munge.socket" 2>/dev/null | unmunge -S "$STATE/munge/munge.socket" >/dev/null 2>&1
}

start_munge() {
  if munge_ok; then return 0; fi
  stop_pid "$STATE/run/munged.pid" munged
  if [ ! -s "$STATE/munge/munge.key" ]; then
    mungekey --create --keyfile="$STATE/munge/munge.key" --force
    say "created a munge key in $STATE/munge"
  fi
  chmod 0600 "$STATE/munge/munge.key"
  rm -f "$STATE/munge/munge.socket" "$STATE/munge/munge.socket.lock"
  munged --key-file="$STATE/munge/munge.key" --socket="$STATE/munge/munge.socket" \
    --pid-file="$STATE/run/munged.pid" --log-file="$STATE/log/munged.log" \
    --seed-file="$STATE/munge/munged.seed" --force
  local i
  for i in $(seq 1 20); do munge_ok && { say "munged up"; return 0; }; sleep 0.5; done
  die "munged did not start: see $STATE/log/munged.log"
}

ctld_ok() { pid_alive "$STATE/run/slurmctld.pid" slurmctld && scontrol ping 2>/dev/null | grep -q UP; }

node_state() { sinfo -h -N -n "$NODE" -o '%T' 2>/dev/null | head -n1; }

up() {
  need_root
  need_packages
  mkdir -p "$STATE"/{munge,ctld,spool,run,log}
  chmod 0700 "$STATE/munge"
  local changed=0
  write_config && changed=1
  if [ "$changed" -eq 1 ] && { pid_alive "$STATE/run/slurmctld.pid" slurmctld || pid_alive "$STATE/run/slurmd.pid" slurmd; }; then
    say "config changed: restarting the daemons"
    stop_daemons
  fi
  start_munge
  if ! ctld_ok; then
    stop_pid "$STATE/run/slurmctld.pid" slurmctld
    slurmctld -f "$CONF"
    local i
    for i in $(seq 1 60); do ctld_ok && break; sleep 0.5; done
    ctld_ok || die "slurmctld did not start: see $STATE/log/slurmctld.log"
    say "slurmctld up"
  fi
  if ! pid_alive "$STATE/run/slurmd.pid" slurmd; then
    slurmd -f "$CONF" -N "$NODE"
    say "slurmd started"
  fi
  local state="" i
  for i in $(seq 1 60); do
    state=$(node_state)
    case "$state" in idle*|mixed*|allocated*|completing*) break ;; esac
    sleep 1
  done
  case "$state" in
    idle*|mixed*|allocated*|completing*) ;;
    down*|drain*)
      scontrol update nodename="$NODE" state=resume 2>/dev/null || true
      sleep 2; state=$(node_state) ;;
  esac
  case "$state" in
    idle*|mixed*|allocated*|completing*) say "cluster up: node $NODE $state, partition $PARTITION" ;;
    *) die "node $NODE is '${state:-unknown}', not idle: see $STATE/log/slurmd.log and slurmctld.log" ;;
  esac
}

stop_daemons() {
  if ctld_ok; then
    local jobs; jobs=$(squeue -h -o '%i' 2>/dev/null || true)
    if [ -n "$jobs" ]; then
      say "cancelling jobs: $(echo "$jobs" | tr '\n' ' ')"
      # shellcheck disable=SC2086
      scancel $jobs 2>/dev/null || true
      sleep 2
    fi
  fi
  stop_pid "$STATE/run/slurmd.pid" slurmd
  stop_pid "$STATE/run/slurmctld.pid" slurmctld
}

down() {
  need_root
  if ! pid_alive "$STATE/run/slurmd.pid" slurmd && ! pid_alive "$STATE/run/slurmctld.pid" slurmctld \
     && ! pid_alive "$STATE/run/munged.pid" munged; then
    say "cluster already down"
    return 0
  fi
  stop_daemons
  stop_pid "$STATE/run/munged.pid" munged
  say "cluster down (state kept in $STATE)"
}

status() {
  local up=1 d f
  for d in munged slurmctld slurmd; do
    f="$STATE/run/$d.pid"
    if pid_alive "$f" "$d"; then
      printf '%-10s running (pid %s)\n' "$d" "$(cat "$f")"
    else
      printf '%-10s stopped\n' "$d"; up=0
    fi
  done
  if [ "$up" -eq 1 ]; then
    sinfo || up=0
  fi
  [ "$up" -eq 1 ] || { say "cluster down"; exit 3; }
}

install_packages() {
  need_root
  if [ -z "$(missing_binaries)" ]; then say "packages already installed"; return 0; fi
  say "installing Debian's ${PACKAGES[*]}"
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${PACKAGES[@]}" >/dev/null \
    || { apt-get update >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${PACKAGES[@]}" >/dev/null; } \
    || die "apt-get install ${PACKAGES[*]} failed"
  need_packages
  say "installed"
}

case "${1:-}" in
  up) up ;;
  down) down ;;
  status) status ;;
  install) install_packages ;;
  *) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2 ;;
esac
