#!/bin/bash
# Screenshots of the real Rerun viewer for docs/: hexagon_fault as `qsmc run` writes it (1400x800) and
# `qsmc compare` of it (1920x1080). Needs the headless packages of docs/viewer.md (Xvfb, Mesa's Vulkan).
# The X screen is more than twice the window's width: the pointer, at the screen's centre, stays outside
# the window (no hover tooltip); the viewer renders at 2x, the PNG is scaled to the window size and
# quantised to 256 colours to keep it small.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
qsmc run scenarios/hexagon_fault.yaml --out "$tmp/run.rrd" -q > /dev/null
qsmc compare scenarios/hexagon_fault.yaml --out "$tmp/cmp" --no-figures > /dev/null || true  # exits 1 by design
shot() {  # FILE.rrd WxH OUT.png
    local w=${2%x*} h=${2#*x}
    xvfb-run -a -s "-screen 0 $((4 * w + 100))x$((2 * h + 100))x24" \
        rerun --screenshot-to "$tmp/shot.png" --window-size "$2" "$1" > /dev/null 2>&1
    python3 - "$tmp/shot.png" "$3" "$w" "$h" <<'PY'
import sys
from PIL import Image
src, dst, w, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
Image.open(src).convert("RGB").resize((w, h), Image.LANCZOS).quantize(256).save(dst, optimize=True)
PY
    echo "wrote $3"
}
shot "$tmp/run.rrd" 1400x800 docs/viewer_run_1400x800.png
shot "$tmp/cmp/compare.rrd" 1920x1080 docs/viewer_compare_1920x1080.png
