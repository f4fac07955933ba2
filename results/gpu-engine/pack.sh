#!/usr/bin/env bash
# Packs what results/gpu-engine/run.sh needs on a GPU machine that has no Rust toolchain and no
# network into .carry/ (ignored by git; the device tool's `carry`):
#   rotorsweep.xz            the release binary, stripped and xz-compressed
#   gpu.xz                   the prebuilt GPU test binary (tests/gpu/)
#   *.deb                    the Vulkan loader and the GL dispatch libraries NVIDIA's ICD links
#                            (the device README's set, amd64), unless --no-loaders
# and says what the tracked tree, .carry/ and both together weigh: the working tree travels in
# 64 MiB, and issue 39 keeps the whole under about 48 MiB (so it fails above that).
# Run from anywhere:  bash results/gpu-engine/pack.sh [--no-loaders]
set -euo pipefail
cd "$(dirname "$0")/../.."
LOADERS=1
if [ "${1:-}" = "--no-loaders" ]; then LOADERS=0; fi
LIMIT=$((48 * 1024 * 1024))
carry=.carry
rm -rf "$carry.partial"
mkdir -p "$carry.partial"
cargo build --release -q
# The test binaries' paths, as cargo reports them (one executable per test target).
cargo test --release --test gpu --no-run --message-format=json -q 2>/dev/null |
  python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["kind"] == ["test"]:
        print(m["target"]["name"], m["executable"])
' > "$carry.partial/tests.txt"
pack() { # name, binary
  strip -o "$carry.partial/$1" "$2"
  xz -T0 -9 -f "$carry.partial/$1"
}
pack rotorsweep target/release/rotorsweep
while read -r name exe; do pack "$name" "$exe"; done < "$carry.partial/tests.txt"
rm "$carry.partial/tests.txt"
if [ "$LOADERS" = 1 ]; then
  # The NVIDIA driver there brings its ICD (libGLX_nvidia), which needs glvnd's dispatch
  # libraries; amd64 whatever this machine is (the device README's recipe).
  lists=$(mktemp -d)
  mkdir -p "$lists/partial"
  o=(-oAPT::Architecture=amd64 -oAPT::Architectures=amd64 "-oDir::State::Lists=$lists")
  apt-get "${o[@]}" update -qq
  (cd "$carry.partial" && apt-get "${o[@]}" download -qq libvulkan1 libegl1 libglvnd0 \
    libopengl0 libgl1 libglx0 libgles2)
  rm -rf "$lists"
fi
rm -rf "$carry"
mv "$carry.partial" "$carry"
tree=$(git ls-files -z | xargs -0 du -cb 2>/dev/null | tail -1 | cut -f1)
packed=$(du -cb "$carry"/* | tail -1 | cut -f1)
total=$((tree + packed))
mib() { awk -v b="$1" 'BEGIN { printf "%.1f MiB", b / 1048576 }'; }
ls -l "$carry"
echo "tracked tree $(mib "$tree") + $carry $(mib "$packed") = $(mib "$total") (limit $(mib "$LIMIT"))"
if [ "$total" -gt "$LIMIT" ]; then
  echo "pack.sh: over the limit: slim results/ or the binaries" >&2
  exit 1
fi
