#!/usr/bin/env bash
# A one-node SLURM cluster on this machine, for running the SLURM profile for real
# (tests/workflow/test_slurm.py, .ci/run). See docs/cluster.md.
#
#   workflows/profiles/slurm/local-cluster.sh start    # install (apt) if missing, start, wait until idle
#   workflows/profiles/slurm/local-cluster.sh status   # exit 0 when the node is idle or busy
#   workflows/profiles/slurm/local-cluster.sh stop     # cancel its jobs, stop every daemon it started
#
# What runs: munged, MariaDB (accounting database), slurmdbd (so that `sacct` works: the
# executor plugin asks `sacct` for job states), slurmctld and slurmd, all as root, all on
# 127.0.0.1, with their keys, state, logs, sockets and pid files under $RIVERSTUDY_SLURM_HOME
# (default /var/tmp/riverstudy-slurm). Only slurm.conf and slurmdbd.conf go to /etc/slurm
# (where every SLURM command looks for them); they carry a marker line, and the script never
# overwrites or removes a file there without it.
#
# The node: CPUs = `nproc`, RealMemory = total memory (`free -m`) less headroom (15 %, at
# least 2 GiB), read at every start. One partition, `standard` (the profile's
# slurm_partition), without a time limit. Memory is a consumable resource (CR_CPU_Memory):
# a job's --mem must fit what is left on the node, as on a real cluster.
#
# Environment: RIVERSTUDY_SLURM_HOME (folder), RIVERSTUDY_SLURM_WAIT (seconds to wait for
# each daemon and for the idle node; default 90), RIVERSTUDY_SLURM_DB_PORT (MariaDB's port on
# 127.0.0.1; default 6833).
set -euo pipefail

HOME_DIR=${RIVERSTUDY_SLURM_HOME:-/var/tmp/riverstudy-slurm}
WAIT=${RIVERSTUDY_SLURM_WAIT:-90}
DB_PORT=${RIVERSTUDY_SLURM_DB_PORT:-6833}
CLUSTER=riverstudy
PARTITION=standard
ETC=/etc/slurm
MARKER="# written by riverstudy workflows/profiles/slurm/local-cluster.sh"
PACKAGES=(munge slurmctld slurmd slurm-client slurmdbd mariadb-server)
NODE=$(hostname -s)

RUN=$HOME_DIR/run
LOG=$HOME_DIR/log
MUNGE_DIR=$HOME_DIR/munge
MUNGE_SOCKET=$MUNGE_DIR/munge.socket
DB_DIR=$HOME_DIR/mysql
DB_SOCKET=$RUN/mysqld.sock

say() { echo "local-cluster: $*"; }
die() { echo "local-cluster: ERROR: $*" >&2; exit 1; }

usage() {
    echo "usage: $0 start|stop|status" >&2
    exit 2
}

# ----------------------------------------------------------------------------- helpers
alive() {  # alive PIDFILE: the process named in the pid file runs
    local pid
    [ -s "$1" ] || return 1
    pid=$(cat "$1" 2>/dev/null) || return 1
    # not kill -0: that fails for other users than root; a zombie is not alive
    [ -n "$pid" ] && [ -r "/proc/$pid/status" ] && ! grep -q '^State:[[:space:]]*Z' "/proc/$pid/status" 2>/dev/null
}

wait_for() {  # wait_for WHAT COMMAND...: until COMMAND succeeds, at most $WAIT seconds
    local what=$1 deadline=$((SECONDS + WAIT))
    shift
    until "$@" >/dev/null 2>&1; do
        if [ "$SECONDS" -ge "$deadline" ]; then
            return 1
        fi
        sleep 1
    done
    say "$what: up"
}

tail_log() {  # the end of a daemon's log, for an error message
    if [ -f "$1" ]; then
        { echo "--- last lines of $1:"; tail -n 15 "$1"; } >&2
    fi
}

stop_pidfile() {  # stop_pidfile NAME PIDFILE: TERM, bounded wait, then KILL
    local name=$1 file=$2 pid
    if ! alive "$file"; then
        rm -f "$file"
        return 0
    fi
    pid=$(cat "$file")
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 1 30); do
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.5
    done
    if kill -0 "$pid" 2>/dev/null; then
        say "$name (pid $pid) ignored SIGTERM for 15 s: SIGKILL"
        kill -KILL "$pid" 2>/dev/null || true
    fi
    rm -f "$file"
    say "$name: stopped"
}

ours_or_absent() {  # the file under /etc/slurm is absent or was written by this script
    [ ! -e "$1" ] || grep -qxF "$MARKER" "$1"
}

node_state() {
    sinfo -h -N -n "$NODE" -o %T 2>/dev/null | head -n 1
}

node_ready() {  # idle, or running jobs (mixed/allocated): either way it schedules
    case "$(node_state)" in
        idle | mixed | allocated | completing) return 0 ;;
        *) return 1 ;;
    esac
}

# ----------------------------------------------------------------------------- checks
require_root() {
    [ "$(id -u)" -eq 0 ] || die "must run as root (it installs packages, writes /etc/slurm and runs the SLURM daemons as root); try: sudo $0 $*"
}

missing_commands() {
    local missing=()
    for command in munged mungekey mariadbd mariadb-install-db mariadb slurmctld slurmd slurmdbd sinfo sbatch sacct sacctmgr scontrol; do
        command -v "$command" >/dev/null 2>&1 || missing+=("$command")
    done
    echo "${missing[@]:-}"
}

install_packages() {
    local missing
    missing=$(missing_commands)
    [ -z "$missing" ] && return 0
    command -v apt-get >/dev/null 2>&1 ||
        die "SLURM is not installed (missing: $missing) and there is no apt-get to install it; install ${PACKAGES[*]} (or your system's equivalents) first"
    say "installing ${PACKAGES[*]} (missing: $missing)"
    # the packages' own services are not started (this script runs the daemons itself): a
    # policy-rc.d that denies every start, for the time of the install, where there is none
    if [ ! -e /usr/sbin/policy-rc.d ]; then
        printf '#!/bin/sh\n%s\nexit 101\n' "$MARKER" >/usr/sbin/policy-rc.d
        chmod 0755 /usr/sbin/policy-rc.d
        trap 'grep -qxF "$MARKER" /usr/sbin/policy-rc.d 2>/dev/null && rm -f /usr/sbin/policy-rc.d' EXIT
    fi
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${PACKAGES[@]}" >"$HOME_DIR/apt.log" 2>&1; then
        say "apt-get install failed; apt-get update, then again"
        DEBIAN_FRONTEND=noninteractive apt-get update -q >>"$HOME_DIR/apt.log" 2>&1 ||
            { tail -n 20 "$HOME_DIR/apt.log" >&2; die "apt-get update failed (log: $HOME_DIR/apt.log)"; }
        DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${PACKAGES[@]}" >>"$HOME_DIR/apt.log" 2>&1 ||
            { tail -n 20 "$HOME_DIR/apt.log" >&2; die "apt-get install ${PACKAGES[*]} failed (log: $HOME_DIR/apt.log)"; }
    fi
    missing=$(missing_commands)
    [ -z "$missing" ] || die "still missing after apt-get install: $missing"
}

# ----------------------------------------------------------------------------- config
node_memory_mb() {  # total memory less headroom: 15 %, at least 2048 MB
    local total headroom
    total=$(free -m | awk '/^Mem:/{print $2}')
    headroom=$((total * 15 / 100))
    [ "$headroom" -ge 2048 ] || headroom=2048
    echo $((total - headroom))
}

write_config() {
    local cpus memory
    cpus=$(nproc)
    memory=$(node_memory_mb)
    [ "$memory" -ge 1024 ] || die "this machine has too little memory for a SLURM node ($(free -m | awk '/^Mem:/{print $2}') MB total)"
    ours_or_absent "$ETC/slurm.conf" ||
        die "$ETC/slurm.conf exists and was not written by this script (a real SLURM installation?): not touching it"
    ours_or_absent "$ETC/slurmdbd.conf" ||
        die "$ETC/slurmdbd.conf exists and was not written by this script: not touching it"
    mkdir -p "$ETC"
    cat >"$ETC/slurm.conf.new" <<EOF
$MARKER
# A one-node cluster on $NODE: $cpus CPUs (nproc), $memory MB (free -m, less headroom).
ClusterName=$CLUSTER
SlurmctldHost=$NODE(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCKET
CredType=cred/munge
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=$HOME_DIR/state/slurmctld
SlurmdSpoolDir=$HOME_DIR/state/slurmd
SlurmctldPidFile=$RUN/slurmctld.pid
SlurmdPidFile=$RUN/slurmd.pid
SlurmctldLogFile=$LOG/slurmctld.log
SlurmdLogFile=$LOG/slurmd.log
# no cgroups: plain process tracking, no CPU binding (jobs get --cpus-per-task CPUs to count on)
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/linux
JobAcctGatherFrequency=10
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU_Memory
SchedulerType=sched/backfill
SlurmdParameters=config_overrides
ReturnToService=2
# accounting through slurmdbd: sacct (job states for the executor plugin, requested CPUs and
# memory for the test) answers from the database
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
AccountingStoragePort=6819
# for slurmdbd connections this names munge's socket
AccountingStoragePass=$MUNGE_SOCKET
AccountingStoreFlags=job_comment
JobCompType=jobcomp/none
MinJobAge=300
KillWait=10
InactiveLimit=0
SlurmdTimeout=300
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=$PARTITION Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
EOF
    mv "$ETC/slurm.conf.new" "$ETC/slurm.conf"
    (
        umask 077
        cat >"$ETC/slurmdbd.conf.new" <<EOF
$MARKER
AuthType=auth/munge
AuthInfo=socket=$MUNGE_SOCKET
DbdHost=localhost
DbdPort=6819
SlurmUser=root
PidFile=$RUN/slurmdbd.pid
LogFile=$LOG/slurmdbd.log
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$DB_PORT
StorageUser=slurm
StoragePass=$(cat "$HOME_DIR/db.pass")
StorageLoc=slurm_acct_db
EOF
        mv "$ETC/slurmdbd.conf.new" "$ETC/slurmdbd.conf"
    )
    say "node $NODE: $cpus CPUs, $memory MB; partition $PARTITION"
}

# ----------------------------------------------------------------------------- daemons
start_munge() {
    alive "$MUNGE_DIR/munged.pid" && return 0
    mkdir -p "$MUNGE_DIR"
    chown munge: "$MUNGE_DIR"
    chmod 0755 "$MUNGE_DIR"  # the socket needs x for all; the key itself is 0600
    if [ ! -s "$MUNGE_DIR/munge.key" ]; then
        runuser -u munge -- mungekey --create --keyfile="$MUNGE_DIR/munge.key"
    fi
    rm -f "$MUNGE_SOCKET" "$MUNGE_SOCKET.lock"
    runuser -u munge -- munged --key-file="$MUNGE_DIR/munge.key" --socket="$MUNGE_SOCKET" \
        --pid-file="$MUNGE_DIR/munged.pid" --log-file="$MUNGE_DIR/munged.log" --seed-file="$MUNGE_DIR/munge.seed" ||
        { tail_log "$MUNGE_DIR/munged.log"; die "munged did not start"; }
    wait_for munged bash -c "munge -S '$MUNGE_SOCKET' -n | unmunge -S '$MUNGE_SOCKET'" ||
        { tail_log "$MUNGE_DIR/munged.log"; die "munged does not answer on $MUNGE_SOCKET"; }
}

db() {  # db SQL: run SQL as MariaDB's root through its socket
    mariadb --no-defaults -S "$DB_SOCKET" -u root -e "$1"
}

start_mariadb() {
    alive "$RUN/mariadb.pid" && return 0
    if [ ! -d "$DB_DIR/mysql" ]; then
        mariadb-install-db --no-defaults --user=root --datadir="$DB_DIR" --skip-test-db \
            --auth-root-authentication-method=socket >"$LOG/mariadb-install.log" 2>&1 ||
            { tail_log "$LOG/mariadb-install.log"; die "mariadb-install-db failed"; }
    fi
    (
        # its own session: a Ctrl-C in the shell that started the cluster does not reach it
        setsid mariadbd --no-defaults --user=root --datadir="$DB_DIR" --socket="$DB_SOCKET" \
            --port="$DB_PORT" --bind-address=127.0.0.1 --skip-name-resolve \
            --pid-file="$RUN/mariadb.pid" --log-error="$LOG/mariadb.log" \
            --innodb-buffer-pool-size=128M --innodb-lock-wait-timeout=900 </dev/null >/dev/null 2>&1 &
    )
    wait_for mariadb db "SELECT 1" || { tail_log "$LOG/mariadb.log"; die "MariaDB did not start (port $DB_PORT)"; }
    db "CREATE DATABASE IF NOT EXISTS slurm_acct_db;
        CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1' IDENTIFIED BY '$(cat "$HOME_DIR/db.pass")';
        GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1';" ||
        die "could not create the accounting database"
}

start_slurmdbd() {
    alive "$RUN/slurmdbd.pid" && return 0
    slurmdbd || { tail_log "$LOG/slurmdbd.log"; die "slurmdbd did not start"; }
    wait_for slurmdbd sacctmgr -n list cluster || { tail_log "$LOG/slurmdbd.log"; die "slurmdbd does not answer"; }
    if ! sacctmgr -n -P list cluster format=cluster | grep -qx "$CLUSTER"; then
        sacctmgr -i add cluster "$CLUSTER" >/dev/null || die "sacctmgr add cluster $CLUSTER failed"
    fi
}

start_slurmctld() {
    local leftovers
    alive "$RUN/slurmctld.pid" && return 0
    slurmctld || { tail_log "$LOG/slurmctld.log"; die "slurmctld did not start"; }
    wait_for slurmctld scontrol ping || { tail_log "$LOG/slurmctld.log"; die "slurmctld does not answer"; }
    # jobs in the saved state are from an earlier life of this cluster whose daemons were killed
    # (a clean stop cancels them): nobody waits for them any more
    leftovers=$(squeue -h -o %i 2>/dev/null || true)
    if [ -n "$leftovers" ]; then
        say "cancelling jobs left from before the controller's last stop: $(tr '\n' ' ' <<<"$leftovers")"
        # shellcheck disable=SC2086
        scancel $leftovers || true
    fi
}

start_slurmd() {
    alive "$RUN/slurmd.pid" && return 0
    slurmd || { tail_log "$LOG/slurmd.log"; die "slurmd did not start"; }
}

wait_until_idle() {
    local deadline=$((SECONDS + WAIT)) state
    while true; do
        state=$(node_state)
        case "$state" in
            idle | mixed | allocated | completing)
                say "node $NODE is $state in partition $PARTITION"
                return 0
                ;;
            *drain* | *down*)
                # a node left down or drained by an earlier run (e.g. killed daemons): resume it
                scontrol update nodename="$NODE" state=resume >/dev/null 2>&1 || true
                ;;
        esac
        if [ "$SECONDS" -ge "$deadline" ]; then
            sinfo -N -l >&2 || true
            scontrol show node "$NODE" >&2 || true
            tail_log "$LOG/slurmd.log"
            tail_log "$LOG/slurmctld.log"
            die "node $NODE is '${state:-unknown}', not idle, after ${WAIT} s"
        fi
        sleep 1
    done
}

# ----------------------------------------------------------------------------- commands
start() {
    require_root start
    mkdir -p "$HOME_DIR" "$RUN" "$LOG" "$HOME_DIR/state/slurmctld" "$HOME_DIR/state/slurmd"
    install_packages
    if [ ! -s "$HOME_DIR/db.pass" ]; then
        (umask 077 && head -c 18 /dev/urandom | base64 | tr -d '/+=' >"$HOME_DIR/db.pass")
    fi
    if ! alive "$RUN/slurmctld.pid"; then
        write_config  # a running controller keeps the configuration it read
    fi
    start_munge
    start_mariadb
    start_slurmdbd
    start_slurmctld
    start_slurmd
    wait_until_idle
}

stop() {
    require_root stop
    if alive "$RUN/slurmctld.pid"; then
        local jobs
        jobs=$(squeue -h -o %i 2>/dev/null || true)
        if [ -n "$jobs" ]; then
            say "cancelling jobs: $(tr '\n' ' ' <<<"$jobs")"
            # shellcheck disable=SC2086
            scancel $jobs || true
            for _ in $(seq 1 20); do
                [ -z "$(squeue -h -o %i 2>/dev/null)" ] && break
                sleep 1
            done
        fi
    fi
    stop_pidfile slurmd "$RUN/slurmd.pid"
    stop_pidfile slurmctld "$RUN/slurmctld.pid"
    stop_pidfile slurmdbd "$RUN/slurmdbd.pid"
    stop_pidfile mariadb "$RUN/mariadb.pid"
    stop_pidfile munged "$MUNGE_DIR/munged.pid"
    say "stopped (state and logs kept in $HOME_DIR)"
}

status() {
    local up=0 state file
    for daemon in munged mariadb slurmdbd slurmctld slurmd; do
        file=$RUN/$daemon.pid
        [ "$daemon" = munged ] && file=$MUNGE_DIR/munged.pid
        if alive "$file"; then
            echo "$daemon: running (pid $(cat "$file"))"
        else
            echo "$daemon: not running"
            up=1
        fi
    done
    if [ "$up" -eq 0 ]; then
        state=$(node_state)
        echo "node $NODE: ${state:-unknown}"
        node_ready || up=1
    fi
    return "$up"
}

case "${1:-}" in
    start) start ;;
    stop) stop ;;
    status) status ;;
    *) usage ;;
esac
