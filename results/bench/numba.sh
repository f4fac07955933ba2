#!/usr/bin/env bash
# The numba f64 RK4 reference (benches/numba_reference.py) against rotorsweep on the same two
# plans: the seed's fresh K sweep (501 points, 300-period transient) and a 48 x 48 Omega x K map
# with the default transient. Writes numba.md and numba-raw.csv (every round's wall time) into
# results/bench/runs/STAMP-MACHINE/ (run.sh's folder when it calls this); results/bench/run.sh calls
# it when numba is installed (pip install numba numpy). Run from the repository root.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -q
bin=$PWD/target/release/rotorsweep
stamp=$(date -u +%Y-%m-%dT%H%MZ)
# shellcheck source=results/bench/machine.sh
. results/bench/machine.sh
dir=${RUN_DIR:-results/bench/runs/$stamp-$(machine_slug)}
mkdir -p "$dir"
rec=$dir/numba.md
commit="$(git rev-parse --short HEAD)$(git diff --quiet -- src shaders benches Cargo.toml Cargo.lock || echo ' (with uncommitted changes)')"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
declare -A PLAN=(
  [k-sweep]="--axis k=0:5:501 --set omega=0.75 --set mu=0.2 --transient 300"
  [map48]="--axis omega=0.05:5:48 --axis k=0:5:48 --set mu=0.2"
)
ROUNDS=${ROUNDS:-3}
engines=(cpu cpu-f32 gpu auto)
# One round runs the reference and then every engine once, so each round's ratios compare
# runs minutes apart; this VM's speed drifts by up to 1.6x within an hour (numba and
# rotorsweep alike), which a single run of each cannot tell from a change in the code.
for name in k-sweep map48; do
  for r in $(seq "$ROUNDS"); do
    python3 benches/numba_reference.py "$name" > "$tmp/$name.json"
    python3 -c "import json; print(json.load(open('$tmp/$name.json'))['wall_s'])" >> "$tmp/$name-numba.wall"
    for e in "${engines[@]}"; do
      t0=$(date +%s.%N)
      # shellcheck disable=SC2086
      $bin scan ${PLAN[$name]} --engine $e --no-hits --no-plots --quiet --out "$tmp/$name-$e" > /dev/null 2>&1
      t1=$(date +%s.%N)
      python3 -c "print($t1 - $t0)" >> "$tmp/$name-$e.wall"
      [ "$r" = "$ROUNDS" ] || rm -rf "$tmp/$name-$e"
    done
  done
done
{
  echo "# numba reference $stamp"
  echo
  echo "- commit: $commit"
  echo "- machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores; numba $(python3 -c 'import numba; print(numba.__version__)')"
  echo "- reference: \`python3 benches/numba_reference.py PLAN\` (f64 RK4, @njit(parallel=True), compile run excluded); rotorsweep: \`rotorsweep scan PLAN --engine E --no-hits --no-plots\`, wall time of the whole scan"
  echo "- $ROUNDS rounds (\`ROUNDS=$ROUNDS bash results/bench/numba.sh\`), each the reference then every engine once; wall s is the median over rounds, vs numba the ratio of medians, and the range the lowest and highest of the rounds' own ratios"
  echo
  echo "| plan | engine | wall s (median) | vs numba | range over rounds | same class as numba |"
  echo "|---|---|---|---|---|---|"
  for name in k-sweep map48; do
    for e in numba "${engines[@]}"; do
      python3 - "$tmp" "$name" "$e" <<'PY'
import csv, json, statistics, sys
tmp, name, e = sys.argv[1:]
walls = lambda who: [float(x) for x in open(f"{tmp}/{name}-{who}.wall")]
nb, mine = walls("numba"), walls(e)
med = statistics.median(mine)
if e == "numba":
    print(f"| {name} | numba f64 | {med:.2f} | 1.0x | {min(mine):.2f}..{max(mine):.2f} s | - |")
    sys.exit()
ratios = [a / b for a, b in zip(nb, mine)]
ref = json.load(open(f"{tmp}/{name}.json"))
rows = list(csv.DictReader(open(f"{tmp}/{name}-{e}/summary.csv")))
engine = json.load(open(f"{tmp}/{name}-{e}/scan.json"))["engine"]["name"]
same = sum(int(r["period"]) == c for r, c in zip(rows, ref["codes"]))
label = e if e != "auto" else f"auto (ran {engine})"
print(f"| {name} | {label} | {med:.2f} | {statistics.median(nb) / med:.1f}x "
      f"| {min(ratios):.1f}x..{max(ratios):.1f}x | {same} of {len(rows)} |")
PY
    done
  done
} > "$rec.partial"
mv "$rec.partial" "$rec"
# Every round's wall time, as measured (the table above gives their medians).
{
  echo "plan,engine,round,wall_s"
  for name in k-sweep map48; do
    for e in numba "${engines[@]}"; do
      awk -v p="$name" -v e="$e" '{ print p "," e "," NR "," $1 }' "$tmp/$name-$e.wall"
    done
  done
} > "$dir/numba-raw.csv"
echo "wrote $rec and $dir/numba-raw.csv"
