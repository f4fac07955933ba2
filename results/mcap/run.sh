#!/usr/bin/env bash
# Regenerates results/mcap/RESULTS.md: hits.mcap streaming cost and peak memory at two grid
# sizes on the GPU engine (128 recorded hits per point). Run from the repository root:
#   bash results/mcap/run.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -q
bin=target/release/rotorsweep
tmp=$(mktemp -d)
out=results/mcap/RESULTS.md
{
  echo "# hits.mcap: cost and memory"
  echo
  echo "Regenerate: \`bash results/mcap/run.sh\`"
  echo
  echo "- date: $(date -u +%Y-%m-%dT%H:%MZ)"
  echo "- commit: $(git rev-parse --short HEAD)$(git diff --quiet || echo ' (with uncommitted changes)')"
  echo "- machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
  echo "- adapter: $($bin adapters 2>/dev/null | head -1)"
  for k in 256 512; do
    echo
    echo "## 256 x $k points, --record 128"
    echo
    echo '```'
    args=(scan --axis omega=0.3:3:256 --axis k=0:5:$k --set mu=0.2 --transient 20 --record 128 --engine gpu --quiet)
    echo "rotorsweep ${args[*]}"
    /usr/bin/time -f "peak RSS: %M KiB" $bin "${args[@]}" --out "$tmp/s$k" 2>&1 | grep -v XDG_RUNTIME
    echo '```'
  done
} > "$out.partial"
mv "$out.partial" "$out"
rm -rf "$tmp"
echo "wrote $out"
