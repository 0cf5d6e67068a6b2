"""Benchmark: one whole flight of a plug-in controller on the compiled plant, in the Python loop, and the built-in
it copies in the compiled loop (one process, interleaved rounds, medians).

The plug-in is the proposed controller subclassed under another name, so its `update` runs in Python (the kernel
does not know the class): the difference between "plug-in plant" and "builtin compiled" is the plant loop's
plumbing plus the controller's own Python update; benchmarks/python_loop.py measures the plumbing alone.

Usage: python benchmarks/plugin_flight.py [--repeat 3] [--scenario scenarios/hexagon_fault.yaml]
"""
import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
import time, statistics
from qsmc import scenario, sim
from qsmc.controllers import registry
from qsmc.controllers.registry import Entry
src = registry.get("proposed")
_classes = {}
def factory(v, g, yaw0=0.0):
    c = src.factory(v, g, yaw0)
    cls = _classes.setdefault(type(c), type("Mine", (type(c),), {}))  # a plug-in: a subclass, its update the same
    c.__class__ = cls
    return c
registry.register(Entry(name="mine", title="a copy", factory=factory, gains=src.gains, doc="copy"))
ap = argparse.ArgumentParser()
ap.add_argument("--repeat", type=int, default=3)
ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "hexagon_fault.yaml"))
args = ap.parse_args()
sc0 = scenario.load(args.scenario)
rows = {"builtin compiled": [], "plug-in plant": [], "plug-in python": []}
for _ in range(args.repeat):
    for label, kind, loop in (("builtin compiled", "proposed", "auto"), ("plug-in plant", "mine", "auto"), ("plug-in python", "mine", "python")):
        sc = scenario.for_controller(sc0, kind)
        s = sim.setup(sc)
        t = time.perf_counter(); log = sim.simulate(s, loop=loop); rows[label].append(time.perf_counter() - t)
        assert log.loop == {"builtin compiled": "compiled", "plug-in plant": "plant", "plug-in python": "python"}[label], log.loop
for k, v in rows.items():
    print(f"{k:18s} {statistics.median(v):.2f} s")
print(f"{sc0.name}: {sc0.cfg.duration:g} s of flight, median of {args.repeat}")
