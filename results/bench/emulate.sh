#!/usr/bin/env bash
# The GPU schedule of the 1024 x 1024 Omega x K map (Omega 0.05..5, default numerics) on
# devices of 2^12 .. 2^20 lanes in flight (84,480: an H100's resident lanes), computed without a device (`rotorsweep bench
# --emulate`): the bucket engine and the queue engine with every point's whole transient,
# and the queue with early exit's work measured on cpu-f32 (64 Omega values by all 1024 K
# values: neighbours in a subgroup are consecutive in K); subgroups of 32 lanes (an NVIDIA
# warp), and of 64 (an AMD wave64) at 2^18 lanes; writes results/bench/studies/gpu-schedule-DATE.md.
# ROTORSWEEP_BIN names the binary (default: build).
set -euo pipefail
cd "$(dirname "$0")/../.."
if [ -n "${ROTORSWEEP_BIN:-}" ]; then bin=$ROTORSWEEP_BIN; else
  cargo build --release -q
  bin=$PWD/target/release/rotorsweep
fi
out=results/bench/studies/gpu-schedule-$(date -u +%Y-%m-%dT%H%MZ).md
{
  echo "# GPU schedule of the 1024 x 1024 map, emulated"
  echo
  echo "Command: \`bash results/bench/emulate.sh\` (\`rotorsweep bench --emulate --lanes-in-flight L"
  echo "--tile-points 1048576 --sample-early-exit 64 [--subgroup 64]\`), commit"
  echo "$(git rev-parse --short HEAD), $(date -u +%Y-%m-%dT%H:%MZ), $(uname -n), $(lscpu | sed -n 's/^Model name: *//p');"
  echo "no device is used. Tiles of 2^20 points (the whole map: a discrete GPU's tile at its"
  echo "rate for 30 s). Lane utilisation is useful lane-steps over the slots issued: each"
  echo "subgroup's width times the steps until its last lane's work ends (a subgroup whose"
  echo "lanes have all returned issues nothing), plus the flat loop's period-end and point-end"
  echo "branches (a hardware adapter's kernel); beside it the same with a subgroup's lanes held"
  echo "at every period end (the period loop of a software adapter). Occupancy is useful"
  echo "lane-steps over every lane in flight in every dispatch. Busy lanes are those with a"
  echo "point at a dispatch's start."
  echo
  for l in 4096 65536 84480 262144 1048576; do
    echo "## --lanes-in-flight $l"
    echo
    $bin bench --emulate --lanes-in-flight $l --tile-points 1048576 --sample-early-exit 64
    echo
  done
  echo "## --lanes-in-flight 262144 --subgroup 64"
  echo
  $bin bench --emulate --lanes-in-flight 262144 --tile-points 1048576 --sample-early-exit 64 --subgroup 64
} > "$out.partial"
mv "$out.partial" "$out"
echo "wrote $out" >&2
