#!/bin/bash
# Screenshots of the real Rerun viewer for docs/: hexagon_fault as `qsmc run` writes it (1400x800), the crashed
# total_rotor_loss run of the proposed controller (1400x800), a run that loses control without crashing (1400x800),
# `qsmc compare` of hexagon_fault (1920x1080), five flights of it in one .rrd opened on the actuation tab (1400x800:
# the tab bars fit), and the worst-flight .rrd of a small sweep in which the proposed controller crashes at one fault
# size and loses control at another (1400x800), and total_rotor_loss's ftc flight (1400x800). Needs the headless packages of docs/viewer.md (Xvfb, Mesa's Vulkan).
# The X screen is more than twice the window's width: the pointer, at the screen's centre, stays outside
# the window (no hover tooltip); the viewer renders at 2x, the PNG is scaled to the window size and
# quantised to 256 colours to keep it small.
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
qsmc run scenarios/hexagon_fault.yaml --out "$tmp/run.rrd" -q > /dev/null
qsmc run scenarios/total_rotor_loss.yaml --controller proposed --out "$tmp/crash.rrd" -q > /dev/null 2>&1 \
    || true  # without the fault detector the proposed controller crashes: exit 1 by design
qsmc run scenarios/hexagon_fault.yaml --set duration=14 --set faults.onset=11 \
    --set "faults.rotor_speed=[{rotor: 1, delta: -600.0}]" --out "$tmp/lost.rrd" -q > /dev/null 2>&1 \
    || true  # it loses control after the fault: its assertions fail, exit 1
qsmc compare scenarios/hexagon_fault.yaml --out "$tmp/cmp" --no-figures > /dev/null || true  # exits 1 by design
qsmc run scenarios/total_rotor_loss.yaml --out "$tmp/ftc.rrd" -q > /dev/null  # ftc loses rotor 2, spins, recovers
python3 - "$tmp/five.rrd" <<'PY'
import sys
from qsmc import rerun_log, scenario, sim
sc = scenario.load("scenarios/hexagon_fault.yaml")
logs = {k: sim.run(scenario.for_controller(sc, k), None).log for k in ("proposed", "tsmc", "btsmc", "aibs")}
tuned = scenario.load("scenarios/hexagon_fault.yaml", ["controller.gains_file=tuned/proposed.yaml"])
logs["proposed_tuned"] = sim.run(tuned, None).log  # a fifth flight, as a plug-in's would be
rerun_log.write_rrd(sys.argv[1], logs, scenario_name="hexagon_fault_five", scenario_text=sc.text, params={},
                    open_tab="actuation")
PY
cat > "$tmp/mini.yaml" <<YAML
name: mini
scenario: $PWD/scenarios/hexagon_fault.yaml
controllers: [proposed, tsmc]
set:
  duration: 20.0
  faults.rotor_speed: [{rotor: 1, delta: 0.0}]
seeds: [1]
grid:
  faults.rotor_speed[0].delta: [-100.0, -600.0, -700.0]
  faults.onset: [12.0]
worst: {k: 2, by: max_post}
YAML
qsmc sweep "$tmp/mini.yaml" --jobs 1 --no-figures --out "$tmp/sweep" > /dev/null  # -700 rad/s: a crash, -600: lost
shot() {  # FILE.rrd WxH OUT.png
    local w=${2%x*} h=${2#*x}
    xvfb-run -a -s "-screen 0 $((4 * w + 100))x$((2 * h + 100))x24" \
        rerun --port "$((30000 + RANDOM % 20000))" --screenshot-to "$tmp/shot.png" --window-size "$2" "$1" \
        > /dev/null 2>&1  # a port of its own: on the default 9876 other programs' live streams would join in
    python3 - "$tmp/shot.png" "$3" "$w" "$h" <<'PY'
import sys
from PIL import Image
src, dst, w, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
Image.open(src).convert("RGB").resize((w, h), Image.LANCZOS).quantize(256).save(dst, optimize=True)
PY
    echo "wrote $3"
}
shot "$tmp/run.rrd" 1400x800 docs/viewer_run_1400x800.png
shot "$tmp/crash.rrd" 1400x800 docs/viewer_crash_1400x800.png
shot "$tmp/lost.rrd" 1400x800 docs/viewer_lost_control_1400x800.png
shot "$tmp/cmp/compare.rrd" 1920x1080 docs/viewer_compare_1920x1080.png
shot "$tmp/five.rrd" 1400x800 docs/viewer_five_actuation_1400x800.png
shot "$tmp/sweep/worst_proposed.rrd" 1400x800 docs/viewer_sweep_worst_1400x800.png
shot "$tmp/ftc.rrd" 1400x800 docs/viewer_total_rotor_loss_1400x800.png
