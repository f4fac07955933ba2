#!/usr/bin/env bash
# Submit a sharded rotorsweep scan as a Slurm job array, and a merge job that runs when every
# shard has finished (afterok). Each array task runs one shard: rotorsweep reads its index from
# SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT / SLURM_ARRAY_TASK_MIN and writes
# $OUT/shard-IIII-of-NNNN. Slurm sends SIGTERM before killing a task at its time limit:
# rotorsweep then stops at the next tile boundary, and a requeued task resumes (--resume).
#
#   bash docs/slurm/scan-array.sh            # edit SHARDS, OUT and the plan below first
set -euo pipefail
SHARDS=${SHARDS:-16}
OUT=${OUT:-$PWD/out/omega-k-1024}
BIN=${BIN:-$PWD/target/release/rotorsweep}
PLAN="--axis omega=0.05:5:1024 --axis k=0:5:1024 --set mu=0.2"
mkdir -p "$OUT/logs"

array=$(sbatch --parsable --array=0-$((SHARDS - 1)) --requeue \
  --job-name=rotorsweep --output="$OUT/logs/%A_%a.log" --time=08:00:00 \
  --gres=gpu:1 --cpus-per-task=4 --signal=TERM@120 \
  --wrap="d=$OUT/shard-\$(printf %04d \$SLURM_ARRAY_TASK_ID)-of-$(printf %04d "$SHARDS");
          if [ -f \$d/manifest.json ]; then $BIN scan --resume \$d;
          else $BIN scan $PLAN --out $OUT; fi")
echo "array job $array"

sbatch --dependency=afterok:"$array" --job-name=rotorsweep-merge \
  --output="$OUT/logs/merge.log" --time=01:00:00 \
  --wrap="$BIN merge $OUT/shard-*-of-* --out $OUT/merged"
