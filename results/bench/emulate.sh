#!/usr/bin/env bash
# The GPU schedule of the 1024 x 1024 Omega x K map (Omega 0.05..5, default numerics) on
# devices of 2^12 .. 2^20 lanes in flight, computed without a device (`rotorsweep bench
# --emulate`): the bucket engine and the queue engine with every point's whole transient,
# and the queue with early exit's work measured on a 128 x 128 cpu-f32 subgrid; writes
# results/bench/gpu-schedule-DATE.md.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -q
bin=$PWD/target/release/rotorsweep
out=results/bench/gpu-schedule-$(date -u +%Y-%m-%d).md
{
  echo "# GPU schedule of the 1024 x 1024 map, emulated"
  echo
  echo "Command: \`bash results/bench/emulate.sh\` (\`rotorsweep bench --emulate --lanes-in-flight L\`),"
  echo "commit $(git rev-parse --short HEAD), $(date -u +%Y-%m-%dT%H:%MZ), $(uname -n); no device is used."
  echo "Tiles of 2^20 points (the whole map: a discrete GPU's tile at its rate for 30 s)."
  echo "Utilisation is useful lane-steps over the slots of every lane in flight in every"
  echo "dispatch; busy lanes are those with a point at a dispatch's start."
  echo
  for l in 4096 65536 262144 1048576; do
    echo "## --lanes-in-flight $l"
    echo
    $bin bench --emulate --lanes-in-flight $l --tile-points 1048576 --sample-early-exit 128
    echo
  done
} > "$out"
echo "wrote $out" >&2
