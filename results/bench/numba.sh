#!/usr/bin/env bash
# The numba f64 RK4 reference (benches/numba_reference.py) against rotorsweep on the same two
# plans: the seed's fresh K sweep (501 points, 300-period transient) and a 48 x 48 Omega x K map
# with the default transient. Writes results/bench/numba-STAMP.md; results/bench/run.sh calls
# it when numba is installed (pip install numba numpy). Run from the repository root.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -q
bin=$PWD/target/release/rotorsweep
stamp=$(date -u +%Y-%m-%dT%H%MZ)
rec=results/bench/numba-$stamp.md
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
declare -A PLAN=(
  [k-sweep]="--axis k=0:5:501 --set omega=0.75 --set mu=0.2 --transient 300"
  [map48]="--axis omega=0.05:5:48 --axis k=0:5:48 --set mu=0.2"
)
{
  echo "# numba reference $stamp"
  echo
  echo "- commit: $(git rev-parse --short HEAD)$(git diff --quiet || echo ' (with uncommitted changes)')"
  echo "- machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores; numba $(python3 -c 'import numba; print(numba.__version__)')"
  echo "- reference: \`python3 benches/numba_reference.py PLAN\` (f64 RK4, @njit(parallel=True), compile run excluded); rotorsweep: \`rotorsweep scan PLAN --engine E --no-hits --no-plots\`, wall time of the whole scan"
  echo
  echo "| plan | engine | wall s | vs numba | same class as numba |"
  echo "|---|---|---|---|---|"
  for name in k-sweep map48; do
    python3 benches/numba_reference.py "$name" > "$tmp/$name.json"
    nb=$(python3 -c "import json; print(round(json.load(open('$tmp/$name.json'))['wall_s'], 2))")
    echo "| $name | numba f64 | $nb | 1.0x | - |"
    for e in cpu cpu-f32 gpu auto; do
      t0=$(date +%s.%N)
      # shellcheck disable=SC2086
      $bin scan ${PLAN[$name]} --engine $e --no-hits --no-plots --quiet --out "$tmp/$name-$e" > /dev/null 2>&1
      t1=$(date +%s.%N)
      python3 - "$tmp/$name.json" "$tmp/$name-$e/summary.csv" "$t0" "$t1" "$name" "$e" <<'PY'
import csv, json, sys
ref = json.load(open(sys.argv[1]))
rows = list(csv.DictReader(open(sys.argv[2])))
engine = json.load(open(sys.argv[2].replace("summary.csv", "scan.json")))["engine"]["name"]
wall = float(sys.argv[4]) - float(sys.argv[3])
same = sum(int(r["period"]) == c for r, c in zip(rows, ref["codes"]))
label = sys.argv[6] if sys.argv[6] != "auto" else f"auto (ran {engine})"
print(f"| {sys.argv[5]} | {label} | {wall:.2f} | {ref['wall_s'] / wall:.1f}x | {same} of {len(rows)} |")
PY
    done
  done
} > "$rec.partial"
mv "$rec.partial" "$rec"
echo "wrote $rec"
