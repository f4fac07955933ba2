#!/usr/bin/env bash
# Submit a sharded rotorsweep scan as a Slurm job array, and a merge job that runs when every
# shard has finished (afterok). Each array task runs one shard: rotorsweep reads its index from
# SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT / SLURM_ARRAY_TASK_MIN and writes
# $OUT/shard-IIII-of-NNNN. Slurm sends SIGTERM before killing a task at its time limit (and
# on `scontrol requeue`): rotorsweep then stops at the next tile boundary, and the requeued
# task resumes (--resume), so the merge is the same as an uninterrupted run's.
#
# Everything comes from the environment (defaults below):
#   PLAN    the scan's plan flags            SHARDS  array tasks (shards)
#   OUT     output directory                 BIN     the rotorsweep binary
#   GPUS    GPUs per task; unset: none requested (CPU-only clusters)
#   CPUS    CPUs per task                    TIME    time limit per task
#   PARTITION  partition to submit to (default: the cluster's)
#
#   PLAN="--axis omega=0.05:5:1024 --axis k=0:5:1024 --set mu=0.2" SHARDS=16 GPUS=1 \
#     bash docs/slurm/scan-array.sh
# Prints the array job id and the merge job id (last line: "merge job N").
set -euo pipefail
SHARDS=${SHARDS:-16}
OUT=${OUT:-$PWD/out/omega-k-1024}
BIN=${BIN:-$PWD/target/release/rotorsweep}
PLAN=${PLAN:-"--axis omega=0.05:5:1024 --axis k=0:5:1024 --set mu=0.2"}
CPUS=${CPUS:-4}
TIME=${TIME:-08:00:00}
mkdir -p "$OUT/logs"

opts=(--requeue --cpus-per-task="$CPUS" --time="$TIME" --signal=TERM@120)
if [ -n "${GPUS:-}" ]; then opts+=(--gres=gpu:"$GPUS"); fi
if [ -n "${PARTITION:-}" ]; then opts+=(--partition="$PARTITION"); fi

array=$(sbatch --parsable --array=0-$((SHARDS - 1)) "${opts[@]}" \
  --job-name=rotorsweep --output="$OUT/logs/%A_%a.log" \
  --wrap="d=$OUT/shard-\$(printf %04d \$SLURM_ARRAY_TASK_ID)-of-$(printf %04d "$SHARDS");
          if [ -f \$d/manifest.json ]; then $BIN scan --resume \$d --quiet;
          else $BIN scan $PLAN --out $OUT --quiet; fi")
echo "array job $array"

merge=$(sbatch --parsable --dependency=afterok:"$array" --job-name=rotorsweep-merge \
  --cpus-per-task="$CPUS" ${PARTITION:+--partition="$PARTITION"} \
  --output="$OUT/logs/merge.log" --time=01:00:00 \
  --wrap="$BIN merge $OUT/shard-*-of-* --out $OUT/merged")
echo "merge job $merge"
