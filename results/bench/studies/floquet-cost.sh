#!/usr/bin/env bash
# The --floquet cost: map48 on cpu and gpu (lavapipe), and the seed's K sweep, each plain and
# with --floquet, alternated, back to back.
set -euo pipefail
bin=${ROTORSWEEP_BIN:-rotorsweep}
t() { "$bin" "$@" --no-hits --no-plots --force --out /tmp/cost-out 2>/dev/null | awk '/^time:/{print $2}'; }
map=(scan --axis omega=0.05:5:48 --axis k=0:5:48 --set mu=0.2)
ks=(scan --axis k=0:5:201 --set omega=0.75 --set mu=0.2 --continuation)
for engine in cpu gpu; do
  for rep in 1 2 3; do
    a=$(t "${map[@]}" --engine $engine); b=$(t "${map[@]}" --engine $engine --floquet)
    echo "map48 $engine rep $rep: plain $a s, --floquet $b s"
  done
done
for rep in 1 2; do
  a=$(t "${ks[@]}" --engine cpu); b=$(t "${ks[@]}" --engine cpu --floquet)
  echo "K sweep 201 continuation cpu rep $rep: plain $a s, --floquet $b s"
done
