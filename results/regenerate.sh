#!/usr/bin/env bash
# Regenerates every study under results/ and results/SUMMARY.md (period ranges, timings).
# Each study folder gets COMMAND (the exact command lines), scan.json (engine, adapter,
# time), summary.csv and the figures. Run from anywhere:  bash results/regenerate.sh [STUDY...]
# (hits.mcap, SVG files and the largest studies' summary.csv, whose summary.parquet is kept, are
# left out of git: they are large and regenerated here; `--redraw` needs them.)
# `--redraw` reruns only the `plot`, `view` and `inspect` lines of each study, on its existing files
# (new figure defaults without rescanning); ROTORSWEEP_BIN names the binary (default: build).
set -euo pipefail
cd "$(dirname "$0")/.."
REDRAW=0
if [ "${1:-}" = "--redraw" ]; then REDRAW=1; shift; fi
if [ -n "${ROTORSWEEP_BIN:-}" ]; then bin=$ROTORSWEEP_BIN; else
  cargo build --release -q
  bin=$PWD/target/release/rotorsweep
fi

redraw() { # study, then its command lines: run the figure ones only
  local study=$1; shift
  for cmd in "$@"; do
    case "$cmd" in
      plot\ *|view\ *|inspect\ *)
        echo "== $study (redraw): rotorsweep $cmd" >&2
        eval "$bin $cmd" > /dev/null 2> >(grep -v XDG_RUNTIME >&2) ;;
    esac
  done
}

run() { # study, then one command line per argument (each a quoted string)
  if [ "$REDRAW" = 1 ]; then redraw "$@"; return; fi
  local study=$1; shift
  rm -rf "results/$study"
  # COMMAND and stdout.txt are written beside the study and moved in at the end: `--force`
  # clears only a directory rotorsweep wrote, so the first command must find none of ours.
  local log; log=$(mktemp -d)
  for cmd in "$@"; do
    echo "rotorsweep $cmd" >> "$log/COMMAND"
    echo "== $study: rotorsweep $cmd" >&2
    # shellcheck disable=SC2086
    eval "$bin $cmd" > "$log/stdout.part" 2> >(grep -v XDG_RUNTIME >&2)
    cat "$log/stdout.part" >> "$log/stdout.txt"
  done
  mkdir -p "results/$study"
  mv "$log/COMMAND" "$log/stdout.txt" "results/$study/"
  rm -rf "$log"
}

want() { [ ${#STUDIES[@]} -eq 0 ] || [[ " ${STUDIES[*]} " == *" $1 "* ]]; }
STUDIES=("$@")

O=results
want fig3a && run fig3a \
  "scan --axis omega=0.05:5:496 --set mu=0 --set k=0 --continuation --engine cpu --out $O/fig3a --force --quiet" \
  "plot $O/fig3a"
want fig3b && run fig3b \
  "scan --axis omega=0.05:5:496 --set mu=0.2 --set k=2.5 --continuation --engine cpu --out $O/fig3b --force --quiet" \
  "plot $O/fig3b"
want fig4a && run fig4a \
  "scan --axis mu=0:0.4:401 --set k=2.5 --set omega=0.75 --continuation --engine cpu --out $O/fig4a --force --quiet" \
  "plot $O/fig4a"
want fig4b && run fig4b \
  "scan --axis k=0:5:501 --set mu=0.2 --set omega=0.75 --continuation --engine cpu --out $O/fig4b --force --quiet" \
  "plot $O/fig4b" \
  "plot $O/fig4b --zoom 0:2.5" \
  "plot $O/fig4b --zoom 2.5:5"
want inspect-k1.75 && run inspect-k1.75 \
  "inspect --set omega=0.75 --set mu=0.2 --set k=1.75 --lyapunov --out $O/inspect-k1.75 --force"
want inspect-k2.75 && run inspect-k2.75 \
  "inspect --set omega=0.75 --set mu=0.2 --set k=2.75 --lyapunov --out $O/inspect-k2.75 --force"
want floquet-k && run floquet-k \
  "scan --axis k=0.8:1.3:51 --set omega=0.75 --set mu=0.2 --continuation --floquet --refine 8 --engine cpu --out $O/floquet-k --force --quiet" \
  "plot $O/floquet-k"
want map-omega-k && run map-omega-k \
  "scan --axis omega=0.1:5:256 --axis k=0:5:256 --set mu=0.2 --floquet --engine gpu --no-hits --out $O/map-omega-k --force --quiet" \
  "plot $O/map-omega-k" \
  "view $O/map-omega-k"
want map-omega-mu && run map-omega-mu \
  "scan --axis omega=0.1:5:256 --axis mu=0:0.4:256 --set k=2.5 --engine gpu --no-hits --out $O/map-omega-mu --force --quiet" \
  "plot $O/map-omega-mu" \
  "view $O/map-omega-mu"
want lyapunov-omega-k && run lyapunov-omega-k \
  "scan --axis omega=0.1:5:256 --axis k=0:5:256 --set mu=0.2 --lyapunov --engine gpu --no-hits --out $O/lyapunov-omega-k --force --quiet" \
  "plot $O/lyapunov-omega-k" \
  "view $O/lyapunov-omega-k"
want map-mu-k && run map-mu-k \
  "scan --axis mu=0:0.4:256 --axis k=0:5:256 --set omega=0.75 --engine gpu --no-hits --out $O/map-mu-k --force --quiet" \
  "plot $O/map-mu-k" \
  "view $O/map-mu-k"
want basin-k3.8 && run basin-k3.8 \
  "scan --axis xj0=-0.45:0.45:64 --axis yj0=-0.45:0.45:64 --set k=3.8 --set mu=0.2 --set omega=0.75 --engine gpu --no-hits --out $O/basin-k3.8 --force --quiet" \
  "plot $O/basin-k3.8"
want coexistence-omega-k && run coexistence-omega-k \
  "scan --axis omega=0.3:3:32 --axis k=0:5:32 --set mu=0.2 --starts 64 --start-range xj=-0.45:0.45 --start-range yj=-0.45:0.45 --engine gpu --no-hits --out $O/coexistence-omega-k --force --quiet" \
  "plot $O/coexistence-omega-k"
want tracks-k && run tracks-k \
  "scan --axis k=0.3:1.3:41 --set omega=0.75 --set mu=0.2 --starts 64 --start-range xj=-0.5:0.5 --start-range yj=-0.5:0.5 --engine cpu --out $O/tracks-k --force --quiet" \
  "plot $O/tracks-k"
want hysteresis-k && run hysteresis-k \
  "scan --axis k=0:5:501 --set mu=0.2 --set omega=0.75 --continuation both --engine cpu --out $O/hysteresis-k --force --quiet" \
  "plot $O/hysteresis-k" \
  "view $O/hysteresis-k"

want design-metrics && run design-metrics \
  "scan --axis p=1.05:2.5:24 --axis d=0:0.6:24 --axis omega=0.3:3:12 --set mu=0.2 --set k=2.5 --engine cpu-f32 --no-hits --no-plots --out $O/design-metrics/grid --force --quiet" \
  "reduce $O/design-metrics/grid --over omega --stat 'fraction:bending_reversal<0.01&coil_current_min>=0' --out $O/design-metrics/safe-over-omega --force" \
  "reduce $O/design-metrics/grid --over omega --stat max:bending_reversal --out $O/design-metrics/bending-over-omega --force" \
  "reduce $O/design-metrics/grid --over omega --stat min:coil_current_min --out $O/design-metrics/coil-over-omega --force"
want design-pd && run design-pd \
  "scan --axis omega=0.5:3:12 --axis k=0:5:12 --axis p=1.05:2:8 --axis d=0.01:0.3:8:log --set mu=0.2 --engine cpu-f32 --no-hits --no-plots --out $O/design-pd/grid --force --quiet" \
  "reduce $O/design-pd/grid --over omega,k --stat fraction:P1 --out $O/design-pd/p1-over-omega-k --force" \
  "reduce $O/design-pd/grid --over omega,k --stat fraction:diverged --out $O/design-pd/diverged-over-omega-k --force" \
  "scan --sample sobol:4096 --range omega=0.5:3 --range k=0:5 --range p=1.05:2 --range d=0.01:0.3:log --seed 1 --set mu=0.2 --engine cpu-f32 --no-hits --no-plots --out $O/design-pd/sobol --force --quiet" \
  "reduce $O/design-pd/sobol --over omega,k --stat fraction:P1 --bins 8 --out $O/design-pd/sobol-p1 --force"

[ "$REDRAW" = 1 ] && exit 0
python3 results/summarize.py > results/SUMMARY.md
echo "wrote results/SUMMARY.md" >&2
