"""The equal-budget protocol (issue 11): tune all four controllers alike, then `python -m qsmc.report`.

Every controller is tuned by `qsmc tune` with the same training file (tuned/train.yaml: the hexagon with the
Table 3 disturbance and the Table 4 model error, no Table 5 fault, three seeds), the same number of trials and
the same sampler seed. The gains go to tuned/<kind>.yaml with tuned/<kind>.summary.json; the studies to
tuned/studies/<kind>.db (not shipped; running this again resumes them, or finds them finished). Then

    python -m qsmc.report

judges the tuned gains on the held-out Cases 0-3 beside the paper's gains (docs/reproduction.md).

    PYTHONPATH=. python scripts/equal_budget.py [--jobs N] [--kinds proposed,tsmc,btsmc,aibs]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from qsmc import tune  # noqa: E402
from qsmc.controllers import registry  # noqa: E402

TRAIN = ROOT / "tuned" / "train.yaml"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--kinds", default=",".join(registry.builtin_names()))
    args = ap.parse_args(argv)
    training = tune.load_training(TRAIN)
    print(f"{len(training.flights)} training flights, {training.cfg['trials']} trials per controller", flush=True)
    for kind in args.kinds.split(","):
        t0 = time.perf_counter()
        out = ROOT / "tuned" / f"{kind}.yaml"
        with tune.Runner("local", args.jobs) as runner:
            res = tune.tune(kind, training, ROOT / "tuned" / "studies" / f"{kind}.db", runner,
                            progress=lambda n, v, b: print(f"  {kind} trial {n:3d}: {v:.5g} (best {b:.5g})", flush=True))
            res.defaults_value, _ = tune.defaults_value(kind, training, runner)
        tune.write_outputs(res, training, out, ROOT / "tuned" / "studies" / f"{kind}.db")
        print(f"{kind}: best {res.best_value:.5g} m (trial {res.best_number}); today's gains {res.defaults_value:.5g} m; "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
