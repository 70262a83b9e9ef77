#!/usr/bin/env bash
# A one-machine Slurm cluster (Debian's slurm-wlm, with slurmdbd on MariaDB so that `sacct` works), and a study's
# job array on it: `dfps-nav experiment SPEC --emit slurm`, sbatch, the report as a dependent job, sacct.
#
#   sudo launch_docs/slurm/single_node.sh                       # configs/experiments/slurm_smoke.toml: two short runs
#   sudo launch_docs/slurm/single_node.sh configs/experiments/paper.toml --keep   # a real study; leave the daemons up
#
# Run as root from anywhere in the checkout (it installs packages and starts daemons). Everything listens on
# 127.0.0.1 only. The daemons are stopped at the end unless --keep is given. Nothing here is needed on a real
# cluster: there, `dfps-nav experiment SPEC --emit slurm > study.sbatch && sbatch study.sbatch` is the whole job.
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
SPEC=configs/experiments/slurm_smoke.toml
KEEP=0
for a in "$@"; do
  case "$a" in
    --keep) KEEP=1 ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) SPEC=$a ;;
  esac
done
[ "$(id -u)" = 0 ] || { echo "single_node.sh: run as root (it installs slurm-wlm and starts its daemons)" >&2; exit 2; }
cd "$ROOT"
BIN=${DFPS_NAV:-$ROOT/target/release/dfps-nav}
if [ ! -x "$BIN" ]; then
  echo "== building $BIN"
  cargo build --release --bin dfps-nav
fi

say() { echo "== $*"; }

# --- packages --------------------------------------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v slurmdbd >/dev/null || ! command -v mariadbd >/dev/null; then
  say "installing slurm-wlm, slurmdbd, munge, mariadb-server"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    slurm-wlm slurmdbd slurm-client munge mariadb-server mariadb-client >/dev/null
fi
say "$(slurmctld -V)"

HOST=$(hostname -s)
CPUS=$(nproc)
MEM=$(awk '/MemTotal/ {print int($2 / 1024 * 0.9)}' /proc/meminfo)
CLUSTER=dfps
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge /run/mysqld /run/slurm
chown slurm:slurm /var/spool/slurmctld /var/log/slurm /run/slurm
chown munge:munge /run/munge
chown mysql:mysql /run/mysqld

# --- munge (authentication between the daemons) ------------------------------------------------------------
if [ ! -s /etc/munge/munge.key ]; then
  dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
  chown munge:munge /etc/munge/munge.key && chmod 400 /etc/munge/munge.key
fi
pgrep -x munged >/dev/null || runuser -u munge -- /usr/sbin/munged
munge -n | unmunge >/dev/null

# --- MariaDB and slurmdbd (the accounting sacct reads) -------------------------------------------------------
if ! pgrep -x mariadbd >/dev/null; then
  [ -d /var/lib/mysql/mysql ] || mariadb-install-db --user=mysql --datadir=/var/lib/mysql >/dev/null
  runuser -u mysql -- /usr/sbin/mariadbd --datadir=/var/lib/mysql --bind-address=127.0.0.1 --skip-networking=0 \
    --socket=/run/mysqld/mysqld.sock >/var/log/slurm/mariadb.log 2>&1 &
  for _ in $(seq 60); do mariadb -e 'select 1' >/dev/null 2>&1 && break; sleep 0.5; done
fi
mariadb -e "CREATE DATABASE IF NOT EXISTS slurm_acct_db;
  CREATE USER IF NOT EXISTS 'slurm'@'localhost' IDENTIFIED BY 'dfps-slurm';
  GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost'; FLUSH PRIVILEGES;"

cat >/etc/slurm/slurmdbd.conf <<EOF
AuthType=auth/munge
DbdHost=localhost
DbdAddr=127.0.0.1
SlurmUser=slurm
StorageType=accounting_storage/mysql
StorageHost=localhost
StorageUser=slurm
StoragePass=dfps-slurm
StorageLoc=slurm_acct_db
LogFile=/var/log/slurm/slurmdbd.log
PidFile=/run/slurm/slurmdbd.pid
EOF
chown slurm:slurm /etc/slurm/slurmdbd.conf && chmod 600 /etc/slurm/slurmdbd.conf

cat >/etc/slurm/slurm.conf <<EOF
# Written by launch_docs/slurm/single_node.sh: this machine as a one-node cluster, on 127.0.0.1 only.
ClusterName=$CLUSTER
SlurmctldHost=$HOST(127.0.0.1)
AuthType=auth/munge
SlurmUser=slurm
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurm/slurmctld.pid
SlurmdPidFile=/run/slurm/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
JobAcctGatherType=jobacct_gather/linux
JobCompType=jobcomp/none
NodeName=$HOST NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=local Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
EOF

pgrep -x slurmdbd >/dev/null || slurmdbd
for _ in $(seq 60); do sacctmgr -n list cluster >/dev/null 2>&1 && break; sleep 0.5; done
sacctmgr -i -Q add cluster "$CLUSTER" >/dev/null 2>&1 || true
pgrep -x slurmctld >/dev/null || slurmctld
pgrep -x slurmd >/dev/null || slurmd
for _ in $(seq 60); do sinfo -h -o %T 2>/dev/null | grep -qx idle && break; sleep 0.5; done
say "cluster up: $(sinfo -h -o '%P %D %c %T')"

stop_daemons() {
  [ "$KEEP" = 1 ] && { say "daemons left running (--keep); stop them with: scontrol shutdown; pkill slurmdbd; pkill mariadbd; pkill munged"; return; }
  say "stopping the daemons"
  scontrol shutdown >/dev/null 2>&1 || true
  pkill -x slurmdbd || true
  pkill -x mariadbd || true
  pkill -x munged || true
}
trap stop_daemons EXIT

# --- the study ---------------------------------------------------------------------------------------------
OUT=$("$BIN" experiment "$SPEC" --emit slurm --slurm-cpus "$CPUS" --slurm-time 01:00:00 > /tmp/dfps_study.sbatch && \
      sed -n 's/^#SBATCH --output=\(.*\)\/slurm\/.*/\1/p' /tmp/dfps_study.sbatch)
SCRIPT=$OUT/slurm/study.sbatch
mv /tmp/dfps_study.sbatch "$SCRIPT"
say "job script: $SCRIPT"
JOB=$(sbatch --parsable "$SCRIPT")
REPORT=$(sbatch --parsable --dependency=afterany:"$JOB" --job-name=dfps-report --chdir="$ROOT" \
  --output="$OUT/slurm/%x_%j.out" --wrap "$BIN experiment $SPEC --report-only --quiet")
say "submitted array $JOB and report $REPORT; waiting"
while squeue -h -j "$JOB,$REPORT" 2>/dev/null | grep -q .; do sleep 5; done
# slurmdbd records the last state a moment after the job leaves the queue.
sleep 3
say "sacct -j $JOB,$REPORT"
sacct -j "$JOB,$REPORT" -X --format=JobID%16,JobName%22,State%11,ExitCode,Elapsed,AllocCPUS
FAILED=$(sacct -n -X -j "$JOB,$REPORT" -o State | grep -vc COMPLETED || true)
say "result files:"
ls "$OUT"/runs/*/result.json
[ "$FAILED" = 0 ] || { echo "single_node.sh: $FAILED job(s) did not complete; logs in $OUT/slurm/" >&2; exit 1; }
say "report: $OUT/README.md"
