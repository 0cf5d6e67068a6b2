"""A/B: this tree against another git revision, back to back on this machine: benchmarks/run.py's (a), (b), (c), (e).

The other revision is unpacked from git into a temporary directory (with this tree's compiled kernel, so its
qsmc/_kernel.c must be this tree's). Fresh processes alternate between the two trees (`--rounds` of each); each
flies (a) raw mj_step, (b) the closed loop, (c) the same writing its .rrd, (e) (b) with run.py's EFFECTS, `--repeat`
times interleaved, and reports the medians of the per-round ratios b/a, c/a, e/b and, less sensitive to a shared
machine's load than wall time, the CPU seconds (all threads) that the .rrd adds to a run (c - b) and the effects add
(e - b). Prints one line per process and the medians per tree.

Usage: python benchmarks/ab.py [--base main] [--rounds 3] [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import json, statistics, sys, time
sys.path.insert(0, sys.argv[1] + "/benchmarks")
from run import EFFECTS, raw_floor
from qsmc import scenario, sim
sc_path, repeat, out = sys.argv[2], int(sys.argv[3]), sys.argv[4]
floor = raw_floor(scenario.load(sc_path))[0]
fns = {"a": floor, "b": lambda: sim.run(scenario.load(sc_path), None).summary,
       "c": lambda: sim.run(scenario.load(sc_path), out).summary,
       "e": lambda: sim.run(scenario.load(sc_path, EFFECTS), None).summary}
for f in fns.values():
    f()
wall = {k: [] for k in fns}
cpu = {k: [] for k in fns}
for _ in range(repeat):
    for k, f in fns.items():
        t0, c0 = time.perf_counter(), time.process_time()
        f()
        wall[k].append(time.perf_counter() - t0)
        cpu[k].append(time.process_time() - c0)
r = lambda x, y: statistics.median(p / q for p, q in zip(wall[x], wall[y]))
print(json.dumps({"b/a": r("b", "a"), "c/a": r("c", "a"), "e/b": r("e", "b"),
                  "a": statistics.median(wall["a"]),
                  "cpu c-b": statistics.median(p - q for p, q in zip(cpu["c"], cpu["b"])),
                  "cpu e-b": statistics.median(p - q for p, q in zip(cpu["e"], cpu["b"]))}))
"""


def unpack(rev: str, into: Path) -> Path:
    """`rev`'s tree in `into`, with this tree's compiled kernel (refused if the kernel sources differ)."""
    for src in ("qsmc/_kernel.c", "qsmc/_kernel_layout.h"):
        other = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{src}"], capture_output=True).stdout
        if other != (ROOT / src).read_bytes():
            raise SystemExit(f"{src} differs between {rev} and this tree: build {rev} and benchmark it there")
    archive = into / "tree.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "-o", str(archive), rev], check=True)
    tree = into / "tree"
    with tarfile.open(archive) as t:
        t.extractall(tree, filter="data")
    for so in (ROOT / "qsmc").glob("_kernel*.so"):
        shutil.copy2(so, tree / "qsmc" / so.name)
    return tree


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="main")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--scenario", default="scenarios/hexagon_fault.yaml")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="qsmc-ab-"))
    trees = {args.base: unpack(args.base, tmp), "this tree": ROOT}
    results: dict[str, list[dict]] = {k: [] for k in trees}
    for i in range(args.rounds):
        for name, tree in (trees.items() if i % 2 == 0 else reversed(trees.items())):
            out = subprocess.run([sys.executable, "-c", CHILD, str(tree), str(tree / args.scenario), str(args.repeat),
                                  str(tmp / "ab.rrd")], cwd=tree, capture_output=True, text=True,
                                 env=dict(os.environ, PYTHONPATH=str(tree)))
            if out.returncode != 0:
                raise SystemExit(f"{name}: {out.stderr[-2000:]}")
            row = json.loads(out.stdout.strip().splitlines()[-1])
            results[name].append(row)
            print(f"{name:>10} round {i + 1}: " + "  ".join(f"{k} {v:.3f}" for k, v in row.items())
                  + f"  (load {os.getloadavg()[0]:.1f})", flush=True)
    print(f"medians over {args.rounds} processes each (each a median of {args.repeat} interleaved rounds):")
    for name, rows in results.items():
        print(f"{name:>10}: " + "  ".join(f"{k} {statistics.median(r[k] for r in rows):.3f}" for k in rows[0]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
