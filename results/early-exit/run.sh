#!/usr/bin/env bash
# Early exit changes nothing that matters: each study of results/ run with early exit on
# (the default) and off (--no-early-exit) on one engine; classes compared point by point.
# Usage: bash results/early-exit/run.sh STUDY:ENGINE[:perturb]...  (e.g. fig4b:cpu:perturb)
# `:perturb` adds the noise floor of the comparison: early exit off again, from an initial
# state 1e-12 away (xj0 = 0.01 + 1e-12): how many classes a change in the 12th digit moves.
# With no arguments: the seed's four studies on cpu, cpu-f32 and gpu, the three maps on gpu
# and cpu-f32. Appends to results/early-exit/REPORT.md (rows, changed points, timings).
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -q
out=results/early-exit
work=${TMPDIR:-/tmp}/rotorsweep-early-exit
mkdir -p "$work"
# A copy, so a rebuild while this runs cannot mix two binaries in one comparison.
cp target/release/rotorsweep "$work/rotorsweep"
# The commit of that binary: HEAD may move while this runs.
commit="$(git rev-parse --short HEAD)$(git diff --quiet -- src shaders || echo ' with uncommitted changes')"
bin=$work/rotorsweep
pairs=("$@")
if [ ${#pairs[@]} -eq 0 ]; then
  for s in fig3a fig3b fig4a fig4b; do for e in cpu cpu-f32 gpu; do pairs+=("$s:$e"); done; done
  for s in map-omega-k map-omega-mu map-mu-k; do for e in gpu cpu-f32; do pairs+=("$s:$e"); done; done
fi
rm -f "$work/times.txt" "$work/rows.md" "$work/changes.md"
touch "$work/changes.md"
for pair in "${pairs[@]}"; do
  study=${pair%%:*}; rest=${pair#*:}; engine=${rest%%:*}
  modes="on off"; [[ $rest == *:perturb ]] && modes="on off perturbed"
  # The study's scan line, with the engine swapped and no outputs but summary.csv.
  cmd=$(grep -m1 '^rotorsweep scan' "results/$study/COMMAND" | sed -e 's/^rotorsweep //' \
        -e "s/--engine [a-z0-9-]*/--engine $engine/" -e 's/--out [^ ]*//' -e 's/--quiet//' -e 's/--force//' -e 's/--no-hits//' -e 's/--no-plots//')
  for mode in $modes; do
    # --early-exit: on for continuation sweeps too (the default there is off).
    flag="--early-exit"; [ $mode = off ] && flag="--no-early-exit"
    [ $mode = perturbed ] && flag="--no-early-exit --initial 0,0,0.010000000001,0,0,0,0,0"
    dir="$work/$study-$engine-$mode"
    # shellcheck disable=SC2086
    $bin $cmd $flag --no-plots --no-hits --quiet --out "$dir" --force > "$dir.stdout"
    grep -E '^time:' "$dir.stdout" | sed "s/^/$study $engine $mode /" >> "$work/times.txt"
  done
  python3 "$out/compare.py" "$work/$study-$engine-off/summary.csv" \
    "$work/$study-$engine-on/summary.csv" "$study / $engine" > "$work/one.md"
  if [ -d "$work/$study-$engine-perturbed" ]; then
    python3 "$out/compare.py" "$work/$study-$engine-off/summary.csv" \
      "$work/$study-$engine-perturbed/summary.csv" "$study / $engine, off vs off from a start 1e-12 away" \
      > "$work/floor.md"
    cat "$work/floor.md" >> "$work/one.md"
  fi
  head -n 1 "$work/one.md" >> "$work/rows.md"
  if [ "$(wc -l < "$work/one.md")" -gt 1 ]; then
    echo "- $study / $engine:" >> "$work/changes.md"
    tail -n +2 "$work/one.md" >> "$work/changes.md"
  fi
  echo "$study / $engine: $(grep -c '' "$work/$study-$engine-on/summary.csv") rows" >&2
done
{
  echo
  echo "## $(date -u +%Y-%m-%dT%H%MZ), commit $commit, $(nproc) cores"
  echo
  echo "| study / engine | points | same class | agreement |"
  echo "|---|---|---|---|"
  cat "$work/rows.md"
  echo
  echo "Points whose class changed:"
  echo
  cat "$work/changes.md"
  echo
  echo "Times (on, off):"
  echo
  echo '```'
  cat "$work/times.txt"
  echo '```'
} >> "$out/REPORT.md"
rm -f "$work/times.txt" "$work/rows.md" "$work/changes.md" "$work/one.md"
