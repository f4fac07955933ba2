#!/usr/bin/env bash
# Regenerates results/gpu-engine/RESULTS.md: GPU engine speed on a 64k-point fresh scan (in
# both kernel loop shapes, and the same scan on the cpu engine), the dispatch figures of
# `bench` on this device, the same grid by continuation and with --lyapunov, GPU-vs-rk45
# validation on the 32 x 32 acceptance map, the seed's continuation K sweep (one chain) on gpu
# vs cpu, and the emulated 1024 x 1024 schedule. Run from the repository root:
#   bash results/gpu-engine/run.sh
# It is the one script to run where a real GPU is lent (issue 14: under 8 minutes there), so
# what a GPU machine measures best comes first: the loop shapes and the dispatch figures. On a
# lent device, keep what it wrote even if the limit cuts it short:
#   timeout 540 bash results/gpu-engine/run.sh; cp results/gpu-engine/RESULTS.md* "$OUT"/
set -euo pipefail
cd "$(dirname "$0")/../.."
t0=$(date +%s)
cargo build --release -q
t1=$(date +%s)
bin=target/release/rotorsweep
tmp=$(mktemp -d)
out=results/gpu-engine/RESULTS.md
exec 3>"$out.partial"
{
  echo "# GPU engine: speed and validation"
  echo
  echo "Regenerate: \`bash results/gpu-engine/run.sh\`"
  echo
  echo "- date: $(date -u +%Y-%m-%dT%H:%MZ)"
  echo "- commit: $(git rev-parse --short HEAD)$(git diff --quiet || echo ' (with uncommitted changes)')"
  echo "- machine: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores"
  echo "- adapters: $($bin adapters 2>/dev/null | tr '\n' ' ')"
  if $bin adapters 2>/dev/null | grep -qE ', (DiscreteGpu|IntegratedGpu|VirtualGpu)\)'; then
    echo "- GPU: a hardware adapter is present (see adapters above)"
  else
    echo "- GPU: none on this machine; every gpu row below is the software adapter (lavapipe), which shares the CPU's cores"
  fi
} >&3

scan() { # name, engine, args...
  local name=$1 engine=$2; shift 2
  echo >&3
  echo "## $name ($engine)" >&3
  echo >&3
  echo '```' >&3
  echo "${ROTORSWEEP_GPU_LOOP:+ROTORSWEEP_GPU_LOOP=$ROTORSWEEP_GPU_LOOP }rotorsweep scan $* --engine $engine" >&3
  $bin scan "$@" --engine "$engine" --out "$tmp/$name-$engine" --force --quiet 2>/dev/null >&3
  echo '```' >&3
}

grid=(--axis omega=0.3:3:256 --axis k=0:5:256 --set mu=0.2 --transient 100 --record 64)
scan fresh-64k gpu "${grid[@]}"
scan fresh-64k cpu "${grid[@]}"
# The same fresh grid in the period loop (the software adapters' shape, where a lane waits at
# its period end for its subgroup's longest N): what the flat loop saves on this device.
ROTORSWEEP_GPU_LOOP=period scan fresh-64k-period-loop gpu "${grid[@]}"
# What the dispatches used on this device (lane utilisation, lanes in flight, readback per
# lane-step; on a hardware adapter both loop shapes; issue 14, item 6).
echo >&3; echo "## Dispatch figures on this device (bench, 256k runs, 64 periods)" >&3; echo >&3
echo '```' >&3
echo "rotorsweep bench --no-rk45 --runs 262144 --periods 64" >&3
$bin bench --no-rk45 --runs 262144 --periods 64 2>/dev/null >&3
echo '```' >&3
# The same grid by continuation along Omega: 256 chains, each one lane's on the GPU queue.
scan continuation-64k gpu "${grid[@]}" --continuation
scan continuation-64k cpu-f32 "${grid[@]}" --continuation
# The same grid with the tangent (--lyapunov): the queue's tangent stepping on this device.
scan lyapunov-64k gpu "${grid[@]}" --lyapunov

echo >&3; echo "## GPU vs rk45, 32 x 32 map (Omega 0.3..3 x K 0..5, mu 0.2, fresh)" >&3; echo >&3
echo '```' >&3
echo "rotorsweep validate --axis omega=0.3:3:32 --axis k=0:5:32 --engine gpu --compare 1024" >&3
$bin validate --axis omega=0.3:3:32 --axis k=0:5:32 --engine gpu --compare 1024 2>/dev/null >&3
echo '```' >&3

# One chain, so one lane on the GPU queue: the case `auto` keeps off the GPU. At the numba
# plan's 300-period transient (90M lane-steps, not 237M) since one lane of a GPU steps slowly
# and the script must finish in 8 minutes there.
kargs=(--axis k=0:5:501 --set omega=0.75 --set mu=0.2 --transient 300 --continuation)
scan k-sweep cpu "${kargs[@]}"
scan k-sweep gpu "${kargs[@]}"
python3 - "$tmp/k-sweep-cpu/summary.csv" "$tmp/k-sweep-gpu/summary.csv" >&3 <<'PY'
import csv, sys
a = list(csv.DictReader(open(sys.argv[1])))
b = list(csv.DictReader(open(sys.argv[2])))
def runs(rows):
    out = []
    for r in rows:
        if out and out[-1][2] == r['period']:
            out[-1][1] = r['k']
        else:
            out.append([r['k'], r['k'], r['period']])
    return out
print("\nPeriod windows along K (cpu engine; period 0 = non-synchronous):\n")
for lo, hi, p in runs(a):
    print(f"- K {lo} .. {hi}: {'P' + p if p != '0' else 'non-synchronous'}")
d = [(x['k'], x['period'], y['period']) for x, y in zip(a, b) if x['period'] != y['period']]
print(f"\ngpu vs cpu: {len(a) - len(d)} of {len(a)} points have the same class; differing (K, cpu, gpu): {d}")
PY
# The 1024 x 1024 schedule emulated for 2^18 lanes (a count, the same on every machine; its
# early-exit sample is integrated on cpu-f32, so it runs last).
echo >&3; echo "## 1024 x 1024 schedule at 2^18 lanes in flight (emulated)" >&3; echo >&3
$bin bench --emulate --lanes-in-flight 262144 --sample-early-exit 128 2>/dev/null >&3
echo >&3; echo "Wall time of this script: $(( $(date +%s) - t0 )) s, $(( t1 - t0 )) s of it building (issue 14: under 8 minutes on a GPU machine)." >&3
exec 3>&-
mv "$out.partial" "$out"
rm -rf "$tmp"
echo "wrote $out"
