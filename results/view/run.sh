#!/usr/bin/env bash
# The view.html measurements and screenshots of results/view/README.md: the page of
# results/map-omega-k (256 x 256, no hits) driven in headless chromium, and a 1024 x 1024
# cpu-f32 map with hits (a cheap 2 + 4 period scan: the page's size and speed, not physics).
#   bash results/view/run.sh            (needs chromium, node and npm ci in tests/browser)
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -q
bin=$PWD/target/release/rotorsweep
out=results/view
$bin view results/map-omega-k
drive() { (cd tests/browser && node view_check.mjs "$@"); }
drive ../../results/map-omega-k/view.html /tmp/rotorsweep-view-256 \
  '{"hover":[[120,140]],"click":[120,140],"zoom":[60,100]}' > $out/map-omega-k.json
cp /tmp/rotorsweep-view-256/view-zoom.png $out/map-omega-k.png
big=/tmp/rotorsweep-view-1024
$bin scan --axis omega=2:5:1024 --axis k=0:5:1024 --transient 2 --record 4 --max-period 2 \
  --engine cpu-f32 --no-plots --out $big --force --quiet
/usr/bin/time -f "%e s" $bin view $big 2> $out/view-1024-time.txt
ls -l $big/view.html | awk '{print $5}' > $out/view-1024-bytes.txt
drive $big/view.html /tmp/rotorsweep-view-1024-shots \
  '{"hover":[[500,600]],"click":[500,600],"zoom":[500,600]}' > $out/map-1024.json
python3 - <<'PY'
import json
for name in ["map-omega-k", "map-1024"]:
    d = json.load(open(f"results/view/{name}.json"))
    print(f"{name}: ready {d['ready_ms']} ms, redraw after zoom {d['zoom']['draw_ms']:.2f} ms, "
          f"clicked hits {d['click']['count']}")
PY
