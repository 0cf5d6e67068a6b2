"""Benchmark: what writing the .rrd costs a `qsmc run`, this tree's writer against another git revision's.

One process, interleaved rounds (a shared machine's speed drifts within seconds; per-round ratios cancel it): each
round times (a) raw mj_step of the scenario for its duration (benchmarks/run.py's floor), (c) the whole `qsmc run`
with its .rrd (`sim.run(scenario, path)`, the flight streamed into the writer) with this tree's `qsmc.rerun_log`, and
(c_base) the same with `qsmc/rerun_log.py` as it is at `--base` (default: main), loaded from git in its place. It
prints the medians of the per-round ratios c/a and c_base/a, their difference, and the writer alone on the finished
log (`sim.write_rrd`) for both. The flight and the rest of the run are this tree's in both: only the writer differs.

Usage: python benchmarks/rrd_writer.py [--repeat 7] [--base main] [--scenario scenarios/hexagon_fault.yaml]
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import qsmc  # noqa: E402
from qsmc import rerun_log, scenario, sim  # noqa: E402
from run import raw_floor  # noqa: E402  (benchmarks/run.py's (a))


def base_writer(rev: str):
    """qsmc/rerun_log.py at git revision `rev`, as a module of its own (it imports the rest of this tree's qsmc)."""
    text = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:qsmc/rerun_log.py"], capture_output=True,
                          text=True, check=True).stdout
    spec = importlib.util.spec_from_loader("qsmc._rerun_log_base", loader=None)
    mod = importlib.util.module_from_spec(spec)
    mod.__dict__["__package__"] = "qsmc"
    sys.modules[spec.name] = mod  # its dataclasses look their module up
    exec(compile(text, f"{rev}:qsmc/rerun_log.py", "exec"), mod.__dict__)  # noqa: S102 (a revision of qsmc's own)
    close, write = mod.RrdWriter.close, mod.write_rrd
    if "lost" not in inspect.signature(close).parameters:  # before round 7: no lost-control marks (sim passes them)
        mod.RrdWriter.close = lambda self, flights, lost=None: close(self, flights)
        mod.write_rrd = lambda *a, lost=None, **kw: write(*a, **kw)
    return mod


def using(mod):
    """Make `mod` the module `sim` writes the .rrd with."""
    sys.modules["qsmc.rerun_log"] = mod
    qsmc.rerun_log = mod


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--base", default="main")
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "hexagon_fault.yaml"))
    args = ap.parse_args()
    sc = scenario.load(args.scenario)
    floor = raw_floor(sc)[0]
    new, base = rerun_log, base_writer(args.base)
    out = Path(tempfile.mkdtemp(prefix="qsmc-rrd-bench-")) / "bench.rrd"

    def full(mod):
        def run():
            using(mod)
            sim.run(scenario.load(args.scenario), str(out)).summary  # noqa: B018 (what `qsmc run` prints)
        return run

    def writer(mod, result):
        def write():
            using(mod)
            sim.write_rrd(result, str(out))
        return write

    result = sim.run(scenario.load(args.scenario), None)
    fns = {"a": floor, "c": full(new), "c_base": full(base), "w": writer(new, result), "w_base": writer(base, result)}
    for fn in fns.values():  # warm-up: imports, first compile
        fn()
    times: dict[str, list[float]] = {k: [] for k in fns}
    for i in range(args.repeat):
        order = list(fns) if i % 2 == 0 else ["a", "c_base", "c", "w_base", "w"]  # neither goes first every round
        for k in order:
            t0 = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t0)
    using(new)
    med = {k: statistics.median(v) for k, v in times.items()}
    ratio = {k: statistics.median(x / y for x, y in zip(times[k], times["a"])) for k in ("c", "c_base")}
    diff = statistics.median(x / a - y / a for x, y, a in zip(times["c"], times["c_base"], times["a"]))
    print(f"scenario {Path(args.scenario).name}, median of {args.repeat} interleaved rounds; base = {args.base}")
    print(f"(a) raw mj_step                      {med['a']:.3f} s")
    print(f"(c) qsmc run + .rrd, this tree       {med['c']:.3f} s   c/a = {ratio['c']:.3f}")
    print(f"(c) qsmc run + .rrd, {args.base:<15} {med['c_base']:.3f} s   c/a = {ratio['c_base']:.3f}")
    print(f"    per round: c/a - c_base/a = {diff:+.3f} (median)")
    print(f"writer alone on the finished log: this tree {med['w'] * 1e3:.0f} ms, {args.base} {med['w_base'] * 1e3:.0f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
