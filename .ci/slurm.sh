#!/usr/bin/env bash
# A real one-node Slurm on this machine: munged, slurmctld and slurmd from Debian's
# slurm-wlm and munge. Runs docs/slurm/scan-array.sh unchanged (plan, shards, output and
# binary from the environment), requeues one array task in the middle of its run, and checks
# that the merged summary.csv and hits equal a one-process scan's, byte for byte and bit for
# bit. Needs root and the release binary; about 2 minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=$PWD/target/release/rotorsweep
work=$(mktemp -d /tmp/rotorsweep-slurm.XXXXXX)
chmod 755 "$work"
host=$(hostname -s)
cpus=$(nproc)
mem=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))

mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=rotorsweep-ci
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
KillWait=20
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=ci Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF

# munge: its key from the package, the daemon as its own user.
[ -s /etc/munge/munge.key ] || mungekey --create --force
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
pkill -x munged || true; pkill -x slurmctld || true; pkill -x slurmd || true
sleep 1
runuser -u munge -- /usr/sbin/munged --force
slurmctld -c -i
slurmd -c
for _ in $(seq 60); do
  if sinfo -h -o %T 2>/dev/null | grep -qx idle; then break; fi
  sleep 1
done
sinfo

export BIN OUT=$work/array SHARDS=3 CPUS=1 TIME=00:20:00
export PLAN="--axis omega=0.5:2.5:24 --axis k=0:5:24 --set mu=0.2 --transient 2000 --record 40 --max-period 16 --engine cpu --tile 48"
submitted=$(bash docs/slurm/scan-array.sh)
echo "$submitted"
array=$(echo "$submitted" | awk '/^array job/ {print $3}')
merge=$(echo "$submitted" | awk '/^merge job/ {print $3}')

# Requeue task 1 once it has finished a tile (and before it has finished them all).
shard1=$OUT/shard-0001-of-0003
requeued=no
for _ in $(seq 600); do
  done_tiles=$(python3 -c "import json,sys; print(json.load(open('$shard1/manifest.json'))['complete'])" 2>/dev/null || echo 0)
  if [ "$done_tiles" -ge 1 ]; then
    scontrol requeue "${array}_1"
    requeued=yes
    echo "requeued ${array}_1 after $done_tiles tiles"
    break
  fi
  sleep 0.2
done
[ "$requeued" = yes ] || { echo "task 1 never finished a tile"; exit 1; }

# The one-process scan of the same plan, while Slurm works.
# shellcheck disable=SC2086
"$BIN" scan $PLAN --out "$work/single" --quiet > /dev/null

for _ in $(seq 900); do
  state=$(scontrol show job "$merge" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2 || true)
  case "$state" in COMPLETED) break ;; FAILED|CANCELLED|TIMEOUT|NODE_FAIL) echo "merge job $state"; cat "$OUT"/logs/*.log; exit 1 ;; esac
  sleep 1
done
[ "$state" = COMPLETED ] || { echo "merge job did not finish: $state"; cat "$OUT"/logs/*.log; exit 1; }

grep -q "resuming" "$OUT"/logs/"${array}"_1.log || { echo "task 1 did not resume after its requeue"; cat "$OUT"/logs/"${array}"_1.log; exit 1; }
cmp "$work/single/summary.csv" "$OUT/merged/summary.csv"
python3 - "$work/single/hits.mcap" "$OUT/merged/hits.mcap" <<'PY'
import sys
sys.path.insert(0, "docs/python")
import numpy as np
from load_hits import load_hits
a = load_hits(sys.argv[1]); b = load_hits(sys.argv[2])
def key(p, t, s):
    order = np.lexsort((t, p))
    return p[order], t[order], s[order]
a, b = key(*a), key(*b)
assert all(np.array_equal(x, y) for x, y in zip(a, b)), "merged hits differ"
print(f"slurm: merged hits equal the one-process scan's ({len(a[0])} hits, bit for bit)")
PY
echo "slurm: 3 shards with one requeued mid-run, merged summary.csv identical to one process"

# The usual habit after a partial failure: submit the whole array (and its merge) again. Every
# step is idempotent: a complete shard's task exits 0 with a notice, so the merge's afterok
# fires, and the merge replaces its own earlier output.
cp "$OUT/merged/summary.csv" "$work/merged-first.csv"
again=$(bash docs/slurm/scan-array.sh)
merge2=$(echo "$again" | awk '/^merge job/ {print $3}')
for _ in $(seq 600); do
  state=$(scontrol show job "$merge2" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | cut -d= -f2 || true)
  case "$state" in COMPLETED) break ;; FAILED|CANCELLED|TIMEOUT|NODE_FAIL|DEPENDENCY*) echo "re-submitted merge job $state"; cat "$OUT"/logs/*.log; exit 1 ;; esac
  sleep 1
done
[ "$state" = COMPLETED ] || { echo "re-submitted merge did not finish: $state"; cat "$OUT"/logs/*.log; exit 1; }
grep -q "already complete" "$OUT"/logs/*.log || { echo "no task said its shard was complete"; exit 1; }
cmp "$work/merged-first.csv" "$OUT/merged/summary.csv"
echo "slurm: the whole array re-submitted after it finished: every task exits 0, the merge replaces its own output"
scancel "$array" "$merge" 2>/dev/null || true
