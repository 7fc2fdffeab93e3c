#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, for the campaign test (tests/slurm.rs) and for a
# user who wants to try `pida campaign slurm` without a cluster:
#
#   bash scripts/slurm.sh up DIR     # Debian's slurm-wlm and munge (installed when missing), started
#                                    # with their state, logs and slurm.conf under DIR
#   export SLURM_CONF=DIR/slurm.conf # then sbatch, squeue, scancel, sacct talk to it
#   bash scripts/slurm.sh down DIR   # stops the daemons this script started
#
# Needs root (apt-get, and slurmd starts each job as its user). Everything else stays under DIR: the
# machine's own /etc/slurm is not touched, so an existing Slurm is not disturbed.
set -euo pipefail

cmd=${1:?usage: slurm.sh up|down DIR}
dir=${2:?usage: slurm.sh up|down DIR}
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)

stop() {
    for d in slurmd slurmctld munged; do
        if [ -f "$dir/$d.pid" ]; then
            kill "$(cat "$dir/$d.pid")" 2>/dev/null || true
            rm -f "$dir/$d.pid"
        fi
    done
}

if [ "$cmd" = down ]; then
    stop
    exit 0
fi
[ "$cmd" = up ] || { echo "usage: slurm.sh up|down DIR" >&2; exit 2; }
[ "$(id -u)" = 0 ] || { echo "slurm.sh: needs root (apt-get, slurmd)" >&2; exit 77; }

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
fi

stop
mkdir -p "$dir/munge" "$dir/socket" "$dir/state" "$dir/spool" "$dir/log"
chmod 700 "$dir/munge"
chmod 755 "$dir/socket"
# A key of our own (munged refuses one that others can read).
if [ ! -f "$dir/munge/munge.key" ]; then
    dd if=/dev/urandom of="$dir/munge/munge.key" bs=1024 count=1 status=none
fi
chmod 400 "$dir/munge/munge.key"
munged --key-file="$dir/munge/munge.key" --socket="$dir/socket/munge.socket" \
    --pid-file="$dir/munged.pid" --log-file="$dir/log/munged.log" --seed-file="$dir/munge/seed" \
    --force

host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/MemTotal/ { print int($2 / 1024 / 2) }' /proc/meminfo)
port=$(( 20000 + RANDOM % 20000 ))
cat >"$dir/slurm.conf" <<EOF
ClusterName=pida
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$port
SlurmdPort=$(( port + 1 ))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/socket/munge.socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
MaxArraySize=10001
KillWait=2
SchedulerParameters=sched_interval=2
InactiveLimit=0
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=pida Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
export SLURM_CONF="$dir/slurm.conf"
slurmctld -i
slurmd
# Up when the node takes jobs.
for _ in $(seq 1 60); do
    if sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
        echo "slurm up: SLURM_CONF=$dir/slurm.conf ($host, $cpus CPUs)"
        exit 0
    fi
    sleep 0.5
done
echo "slurm.sh: the node did not come up; logs in $dir/log" >&2
tail -20 "$dir/log/slurmctld.log" "$dir/log/slurmd.log" >&2 || true
exit 1
