"""Choose the baselines' linear gains on Case 0 (no fault), the way docs/baselines.md describes.

[Z25] gives no gains for TSMC, BTSMC or AIBS-ABFNITSMC. qsmc fixes the gains that have a role in the
paper (A, B, beta of the terminal surfaces: Table 2's row of the same role; TSMC's z loop: Table 2's z
row, as the proposed controller) and the robustness gains from the disturbances a designer knows
before the fault (Tables 3-4), and picks the linear gains on Case 0 by coordinate search over a grid,
one gain block at a time (attitude, then x/y, then z):

  minimise  J = RMSE|e_p|[t >= 10 s] / 1 cm + RMSE attitude[t >= 10 s] / 0.01 rad
  subject to  no crash,  rotor saturation <= 2 % of the flight.

J is flat near its optimum (a noise-free, disturbance-free case hardly tells the gains apart), so grid
points within 1 % of the best J are ties, and the tie with the largest gains (the highest sum of grid
ranks) wins: a baseline must not be made fragile by a choice Case 0 cannot justify, and stiffer gains
only help a baseline against the faults of Cases 1-2 (docs/reproduction.md has the sensitivity study).

Case 0 has no fault and no disturbance, so nothing here looks at Cases 1-3. Run:

  PYTHONPATH=. python scripts/tune_baselines.py [--jobs N] [--kinds tsmc,btsmc,aibs]

It prints every grid point and the chosen values; the registered defaults (POSITION_XY, POSITION_Z, ATTITUDE
in qsmc/controllers/tsmc.py, btsmc.py, aibs.py) hold the result.
"""

from __future__ import annotations

import argparse
import itertools
import math
import multiprocessing
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qsmc import compare, scenario  # noqa: E402

CASE0 = ROOT / "scenarios" / "case0_hexagon_nofault.yaml"
MAX_SATURATION = 0.02
TIE = 0.01  # relative J margin within which grid points count as equally good

# (block, {gain: values}); tied gains are written "K1,k" with tuples of values
GRIDS: dict[str, list[tuple[str, dict[str, list]]]] = {
    "tsmc": [
        ("attitude", {"beta": [5.0, 15.0, 50.0], "k": [300.0, 1000.0, 3000.0, 10000.0]}),
        ("position_xy", {"k": [1.0, 3.0, 10.0, 30.0]}),
    ],
    "btsmc": [
        ("attitude", {"k": [2.0, 5.0, 10.0, 20.0, 50.0]}),
        ("position_xy", {"K1": [1.0, 2.0, 4.0], "k": [0.5, 1.0, 2.0]}),
        ("position_z", {"K1": [1.0, 2.0, 4.0], "k": [1.0, 2.0, 4.0]}),
    ],
    "aibs": [
        ("attitude", {"k1": [5.0, 10.0, 20.0], "k3": [5.0, 10.0, 20.0]}),
        ("position_xy", {"c1": [1.0, 2.0, 4.0], "c2": [2.0, 4.0, 8.0]}),
        ("position_z", {"c1": [2.0, 4.0, 8.0], "c2": [1.0, 2.0, 4.0]}),
    ],
}
TIED = {("aibs", "position_xy"): ("lam", lambda g: g["c1"] ** 2 / 4.0),  # integral gain follows c1
        ("aibs", "position_z"): ("lam", lambda g: g["c1"] ** 2 / 4.0)}


def cost(f: compare.Flight, cfg: dict) -> tuple[float, bool]:
    r = f.row
    settle, onset, end = cfg["metrics"]["settle"], cfg["faults"]["onset"], cfg["duration"]
    pre, post = onset - settle, end - onset
    rmse = math.sqrt((pre * r["rmse_pre"] ** 2 + post * r["rmse_post"] ** 2) / (pre + post))
    ok = not f.crashed and r["saturation_fraction"] <= MAX_SATURATION
    return rmse / 0.01 + r["rmse_att"] / 0.01, ok


def _fly(args: tuple[list[str], str]) -> compare.Flight:
    overrides, kind = args
    return compare.fly(scenario.load(CASE0, overrides), kind)


def tune(kind: str, pool, base: dict[str, dict]) -> dict[str, dict]:
    gains = {b: dict(v) for b, v in base.items()}
    for block, grid in GRIDS[kind]:
        points = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]
        jobs = []
        for p in points:
            g = {**gains[block], **p}
            tied = TIED.get((kind, block))
            if tied:
                g[tied[0]] = tied[1](g)
            sets = [f"compare.gains.{kind}.{b}.{k}={v}" for b, blk in gains.items() if b != block
                    for k, v in blk.items() if b != "shaping"]
            sets += [f"compare.gains.{kind}.{block}.{k}={v}" for k, v in g.items()]
            jobs.append((sets, kind))
        flights = pool.map(_fly, jobs, chunksize=1)
        cfg = scenario.load(CASE0).cfg
        scored = []
        print(f"\n{kind} {block}:  J = RMSE|e_p|/1cm + RMSE att/0.01rad on Case 0, t >= 10 s")
        for p, (sets, _), f in zip(points, jobs, flights):
            j, ok = cost(f, cfg)
            g = {s.split("=")[0].rsplit(".", 1)[1]: s.split("=")[1] for s in sets if f".{block}." in s}
            shown = ", ".join(f"{k}={g[k]}" for k in p) + (f", {TIED[(kind, block)][0]}={g[TIED[(kind, block)][0]]}"
                                                          if (kind, block) in TIED else "")
            print(f"  {shown:32s} J={j:7.3f}  rmse_pre={f.row['rmse_pre']:.4f} rmse_post={f.row['rmse_post']:.4f} "
                  f"rmse_att={f.row['rmse_att']:.4f} sat={100 * f.row['saturation_fraction']:.2f}% "
                  f"chatter={f.row['chattering_index']:.3g} crash={'yes' if f.crashed else 'no'}"
                  f"{'' if ok else '  (infeasible)'}")
            if ok:
                scored.append((j, sum(grid[k].index(v) for k, v in p.items()), p))
        best = None
        if scored:
            j_min = min(x[0] for x in scored)
            ties = [x for x in scored if x[0] <= j_min * (1.0 + TIE)]
            j, _, p = max(ties, key=lambda x: (x[1], -x[0]))
            best = (j, p)
            print(f"  best J = {j_min:.3f}; {len(ties)} point(s) within {100 * TIE:g} %; the largest gains among them win")
        if best is None:
            print(f"  no feasible point for {kind} {block}; keeping {gains[block]}")
            continue
        gains[block].update(best[1])
        tied = TIED.get((kind, block))
        if tied:
            gains[block][tied[0]] = tied[1](gains[block])
        edge = [k for k, v in best[1].items() if v in (grid[k][0], grid[k][-1]) and len(grid[k]) > 1]
        print(f"  -> {kind} {block}: {best[1]} (J = {best[0]:.3f})" + (f"; at the grid edge in {edge}" if edge else ""))
    return gains


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=compare.default_jobs())
    ap.add_argument("--kinds", default="tsmc,btsmc,aibs")
    args = ap.parse_args(argv)
    defaults = scenario.load(CASE0).cfg["compare"]["gains"]
    with multiprocessing.get_context("spawn").Pool(args.jobs) as pool:
        for kind in args.kinds.split(","):
            base = {b: v for b, v in defaults[kind].items() if b != "shaping"}
            chosen = tune(kind, pool, base)
            print(f"\n== {kind}: chosen gains")
            for b, v in chosen.items():
                print(f"   {b}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
