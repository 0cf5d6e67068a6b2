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


def write_readme(times: dict[str, float] | None = None) -> Path:
    """tuned/README.md: what is here and each study's result, from the summaries."""
    import json

    rows = []
    for kind in registry.builtin_names():
        p = ROOT / "tuned" / f"{kind}.summary.json"
        if p.is_file():
            s = json.loads(p.read_text(encoding="utf-8"))
            gains = "; ".join(f"{b}: " + ", ".join(f"{k} = {v:.4g}" for k, v in blk.items()) for b, blk in s["gains"].items())
            rows.append(f"| {kind} | {s['trials']} | {s['best_trial']} | {s['best_value']:.5f} | "
                        f"{s['defaults_value']:.5f} | {sum(v >= 1.0 for v in s['trial_values'])} | {gains} |")
    text = "\n".join([
        "# Equal-budget gains (issue 11)", "",
        "Written by `PYTHONPATH=. python scripts/equal_budget.py` (docs/tuning.md); judged in docs/reproduction.md.", "",
        "- `train.yaml`: the training set: Case 0 and `train_hexagon_disturbed.yaml` (the hexagon with the Table 3",
        "  disturbance, its phase drawn per seed, and the Table 4 model error) at seeds 1-3; no fault, no noise.",
        "- `<kind>.yaml`: the best trial's gains, a gains file a scenario names (`controller.gains_file`,",
        "  `compare.gains.<kind>.gains_file`); `<kind>.summary.json`: the study (every trial's objective, the",
        "  best trial's per-flight costs, the sampler, the objective of today's gains on the same flights).",
        "- `studies/` (not in git): the SQLite studies; running the script again resumes or finds them finished.", "",
        "| controller | trials | best trial | best objective [m] | today's gains [m] | trials with objective ≥ 1 m (failing flights) | gains |",
        "|---|---:|---:|---:|---:|---:|---|", *rows, ""])
    out = ROOT / "tuned" / "README.md"
    out.write_text(text, encoding="utf-8")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--kinds", default=",".join(registry.builtin_names()))
    ap.add_argument("--readme-only", action="store_true", help="only rewrite tuned/README.md from the summaries")
    args = ap.parse_args(argv)
    if args.readme_only:
        print(f"wrote {write_readme()}")
        return 0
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
    print(f"wrote {write_readme()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
