#!/usr/bin/env bash
# Runs a nulltrack job on Slurm end to end on this machine: starts a one-node cluster on the
# loopback address (munged, slurmctld, slurmd from Debian's slurm-wlm 22.05, which
# scripts/setup.sh --tests installs; root needed), submits a pilot, a job array of partial renders that depends on it,
# and a merge that depends on the array, for one frame of tests/data/blob_sequence.toml;
# waits; checks the merged image against one machine's render of the same passes; stops the
# cluster. On a studio's cluster only the three sbatch lines below are needed (with OUT on
# shared storage).
#   scripts/farm/slurm.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/../.."
if ! command -v slurmctld > /dev/null; then
    echo "slurm.sh: no slurmctld: run scripts/setup.sh --tests (it installs Debian's slurm-wlm)" >&2
    exit 1
fi
# shellcheck source=scripts/farm/common.sh
. scripts/farm/common.sh
out=$(realpath -m "${1:-/tmp/nulltrack-slurm}")
rm -rf "$out" && mkdir -p "$out/spool" "$out/state" "$out/logs"
node=$(hostname -s)
cpus=$(nproc)
# Ports of our own, so that a cluster already running here is not disturbed.
cat > "$out/slurm.conf" <<CONF
ClusterName=nulltrack
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=16817
SlurmdPort=16818
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$out/state
SlurmdSpoolDir=$out/spool
SlurmctldPidFile=$out/slurmctld.pid
SlurmdPidFile=$out/slurmd.pid
SlurmctldLogFile=$out/logs/slurmctld.log
SlurmdLogFile=$out/logs/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=render Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$out/slurm.conf
started=()
stop() {
    for p in "${started[@]}"; do kill "$p" 2> /dev/null || true; done
}
trap stop EXIT
if ! pgrep -x munged > /dev/null; then
    mkdir -p /run/munge && chown munge:munge /run/munge 2> /dev/null || true
    runuser -u munge -- munged --force
fi
slurmctld -D -f "$SLURM_CONF" > "$out/logs/slurmctld.out" 2>&1 &
started+=($!)
slurmd -D -f "$SLURM_CONF" -N "$node" > "$out/logs/slurmd.out" 2>&1 &
started+=($!)
for _ in $(seq 60); do
    sinfo -h -o %T 2> /dev/null | grep -qE '^(idle|mixed)' && break
    sleep 1
done
sinfo -h -o %T | grep -qE '^(idle|mixed)' || { echo "the cluster did not come up"; tail "$out"/logs/*; exit 1; }
parts=4
start=$(date +%s%N)
# The job: a pilot, an array of partial renders after it, a merge after them.
pilot=$(sbatch --parsable -o "$out/logs/pilot.log" \
    --wrap "$bin learn $scene --frame 2 -o $out/pilot.ntmaj")
array=$(sbatch --parsable -o "$out/logs/part_%a.log" --array=1-$parts --dependency=afterok:$pilot \
    --wrap "$bin render $scene $args --frames 2-2 --majorant $out/pilot.ntmaj --part \$SLURM_ARRAY_TASK_ID/$parts --no-png -o $out/part_\${SLURM_ARRAY_TASK_ID}_####.exr")
merge=$(sbatch --parsable -o "$out/logs/merge.log" --dependency=afterok:$array \
    --wrap "$bin merge $out/part_*_0002.exr -o $out/frame_0002.exr --majorant-out $out/learned.ntmaj")
for _ in $(seq 300); do
    [ -z "$(squeue -h -j "$pilot,$array,$merge" 2> /dev/null)" ] && break
    sleep 1
done
echo "slurm: pilot $pilot, array $array (${parts} partial renders), merge $merge in $(( ($(date +%s%N) - start) / 1000000 )) ms"
[ -f "$out/frame_0002.exr" ] || { echo "the merge did not run"; tail "$out"/logs/*.log; exit 1; }
check_frame 2 "$out/frame_0002.exr" "$out/pilot.ntmaj" "$out"
echo "OK: the merged frame equals one machine's render"
