#!/usr/bin/env bash
# Records one dated benchmark of every engine in results/bench/runs/STAMP-MACHINE/:
# report.md (the tables) and raw.csv (every timing, from `rotorsweep bench --raw`), and
# refreshes results/bench/LATEST.md, which the README quotes. Run from the repository root:  bash results/bench/run.sh
# RUNS / PERIODS / STARTS override the workload; the second table is the same number of runs
# as a multi-start scan (STARTS starts at each of RUNS / STARTS points, attractor grouping
# included in the time).
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -q
bin=target/release/rotorsweep
RUNS=${RUNS:-65536}
PERIODS=${PERIODS:-32}
STARTS=${STARTS:-16}
stamp=$(date -u +%Y-%m-%dT%H%MZ)
# shellcheck source=results/bench/machine.sh
. results/bench/machine.sh
dir=results/bench/runs/$stamp-$(machine_slug)
mkdir -p "$dir"
rec=$dir/report.md
cmd="rotorsweep bench --runs $RUNS --periods $PERIODS"
{
  echo "# Benchmark $stamp"
  echo
  echo "- command: \`$cmd\` (regenerate: \`bash results/bench/run.sh\`)"
  echo "- commit: $(git rev-parse --short HEAD)$(git diff --quiet -- src shaders benches Cargo.toml Cargo.lock || echo ' (with uncommitted changes)')"
  echo "- machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores, $(grep -m1 'cpu MHz' /proc/cpuinfo | cut -d: -f2 | xargs) MHz, $(grep -o -w 'avx512f' /proc/cpuinfo | head -1 || echo 'no avx512f')"
  echo "- adapters: $($bin adapters 2>/dev/null | tr '\n' ' ')"
  if $bin adapters 2>/dev/null | grep -qE ', (DiscreteGpu|IntegratedGpu|VirtualGpu)\)'; then
    echo "- GPU: a hardware adapter is present (see adapters above)"
  else
    echo "- GPU: none on this machine; the gpu rows are the software adapter (lavapipe), which shares the CPU's cores"
  fi
  echo "- workload: fresh Omega x K scan, Omega 0.5..3 x K 0..5, seed parameters, $PERIODS periods per point; rk45 on 1/16 of the points"
  echo
  $bin bench --runs "$RUNS" --periods "$PERIODS" --raw "$dir/raw-1.csv" 2>/dev/null
  echo
  echo "Multi-start: \`$cmd --starts $STARTS\` ($STARTS Sobol starts in xJ, yJ = -0.4..0.4 at each of $((RUNS / STARTS)) points; the time includes grouping each point's runs into attractors)"
  echo
  $bin bench --runs "$RUNS" --periods "$PERIODS" --starts "$STARTS" --raw "$dir/raw-$STARTS.csv" 2>/dev/null
} > "$rec.partial"
mv "$rec.partial" "$rec"
{ cat "$dir/raw-1.csv"; tail -n +2 "$dir/raw-$STARTS.csv"; } > "$dir/raw.csv"
rm "$dir/raw-1.csv" "$dir/raw-$STARTS.csv"
cp "$rec" results/bench/LATEST.md
echo "wrote $rec"
if python3 -c 'import numba' 2>/dev/null; then
  RUN_DIR=$dir bash results/bench/numba.sh
else
  echo "numba not installed (pip install numba numpy): the numba reference was not run" >&2
fi
