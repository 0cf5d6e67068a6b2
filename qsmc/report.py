"""Regenerate docs/reproduction.md: ``qsmc compare`` on the paper's Cases 0-3, with tables, figures, verdicts.

    qsmc report [--controllers LIST] [--seeds N] [--jobs N] [--docs DIR] [--set PATH=VALUE ...]
    python -m qsmc.report ...        (the same command)

For each case it flies the controllers (the paper's four, and any registered others named by
``--controllers``, plug-ins included) on the shipped scenario, writes the figures to
``docs/figures/<scenario>_*.png``, and writes the measured table and a verdict per claim of [Z25]
Section 4. Every verdict sentence is chosen by a check on the measured numbers (see `_case0` ...
`_case3`): the text says "TSMC crashed" only if it did, and otherwise says what happened instead. The
claims are about the paper's four controllers and are checked among them; other controllers are flown,
tabulated and drawn beside them. Each case is then flown again on seeds 1..N (N >= 10, `qsmc.seeds`:
``seed: s`` and the start moved by `SEED_PERTURB`), with the paper gains and with the equal-budget gains,
and every claim and verdict is restated as "in k of N seeds". A gain-sensitivity study of the baselines
on Case 1 follows, because Case 0 (where the baselines' gains are chosen) hardly constrains their
robustness. The cases and their claims are in `report_claims`, the document's sections in `report_text`; this
module flies them (`build`) and writes the files (`cmd_report`). ``--set`` applies an override to every scenario: a controller's own keys, e.g. a policy's file
(``--set compare.gains.policy.path=policies/hover_loe_ppo.onnx``, as ``qsmc compare`` takes it; the report's
command line records it), or short flights into a temporary directory (the tests). Every flight flies on one
`engines.LocalEngine`.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from . import compare, engines, output, resources, scenario, seeds
from .report_claims import (  # noqa: F401  (report.CASES, report.verdict, report._case1, ... as before the split)
    CASES, CHATTER_RATIO, MIN_SEEDS, PAPER, RIPPLE_RATIO, SEED_PERTURB, TRACK_RMSE, VERDICTS, VISIBLE, WORSE_RATIO,
    Case, Claim, OverSeeds, Variant, _band, _case0, _case1, _case2, _case3, _f, _faster, _mrad, _rec, _when, claims_of, paper_view, verdict,
)
from .report_text import (  # noqa: F401  (report.command, report.readme_with, ... as before the split)
    README_BEGIN, README_END, _acceleration_section, _document, _equal_budget_section, _rel, _section, _seeds_block,
    _seeds_section, _sens_summary, _success, _why, command, readme_with, seeds_verdict, summary_table,
)

ROOT = resources.ROOT  # the shipped scenarios' folder's parent: a checkout, or the package of an installed wheel
TUNED = resources.TUNED  # the equal-budget protocol's gains (scripts/equal_budget.py, qsmc tune)
KEEP = seeds.KEEP_EVERY  # flights whose rows are all that is needed travel back without their log


# gain variants flown on Cases 0 and 1 for the sensitivity study: (kind, gain label, ((value label, sets), ...))
SENSITIVITY = (
    ("tsmc", "attitude.k", tuple((f"{v:g}", (f"attitude.k={v}",)) for v in (300.0, 1000.0, 10000.0))),
    ("tsmc", "position_xy.k, attitude.k", (("1, 100 (soft; as good on Case 0)",
                                            ("position_xy.k=1", "attitude.k=100")),)),
    ("tsmc", "boundary", (("0.05 m (x/y), 0.05 rad (attitude)",
                           ("position_xy.boundary=0.05", "attitude.boundary=0.05")),)),
    ("btsmc", "attitude.k", tuple((f"{v:g}", (f"attitude.k={v}",)) for v in (10.0, 50.0))),
    ("btsmc", "position_xy.K1, k, attitude.k", (("1, 0.5, 2 (soft)",
                                                  ("position_xy.K1=1", "position_xy.k=0.5", "attitude.k=2")),)),
    ("btsmc", "boundary", (("0.05 (all loops)", ("position_xy.boundary=0.05", "position_z.boundary=0.05",
                                                 "attitude.boundary=0.05")),)),
    ("aibs", "attitude.k3", tuple((f"{v:g}", (f"attitude.k3={v}",)) for v in (5.0, 20.0))),
    ("proposed", "position_xy.K, eta", (("3, 3 (Table 2: 1, 1)", ("position_xy.K=3", "position_xy.eta=3")),)),
)


def _sensitivity(engine: engines.LocalEngine | None, jobs: int, overrides: list[str]):
    """Fly the variants of SENSITIVITY on Cases 0 and 1: [(kind, gain, value label, flight 0, flight 1)]."""
    work = []
    for kind, _, variants in SENSITIVITY:
        for _, sets in variants:
            where = "controller" if kind == "proposed" else f"compare.gains.{kind}"  # the shipped files fly proposed
            full = list(overrides) + [f"{where}.{x}" for x in sets]
            for case in (CASES[0], CASES[1]):
                work.append((scenario.load(ROOT / case.scenario, full), kind, KEEP))  # only the metrics are needed
    flights = compare.fly_many(work, jobs, engine)
    out, i = [], 0
    for kind, gain, variants in SENSITIVITY:
        for label, _ in variants:
            out.append((kind, gain, label, flights[i], flights[i + 1]))
            i += 2
    return out


def training_files(tuned: Path = TUNED) -> set[Path]:
    """The scenario files the equal-budget gains were trained on (tuned/train.yaml's `scenarios`)."""
    p = tuned / "train.yaml"
    if not p.is_file():
        return set()
    from . import tune

    return tune.training_files(p)


def tuned_sets(sc: scenario.Scenario, tuned: Path = TUNED, kinds: list[str] | None = None) -> list[str]:
    """--set overrides that fly every controller (of `kinds`, default the paper's four) with a gains file under
    `tuned` on its equal-budget gains."""
    own = sc.cfg["controller"]["kind"]
    out = []
    for kind in kinds or PAPER:
        p = tuned / f"{kind}.yaml"
        if p.is_file():
            out.append(f"{'controller' if kind == own else f'compare.gains.{kind}'}.gains_file={p}")
    return out


def _scaled(profile, path: str, f: float) -> list[str]:
    """--set overrides that multiply a time profile (spec.ProfileSpec) by `f`."""
    if isinstance(profile, (int, float)):
        return [f"{path}={profile * f!r}"] if profile else []
    (kind, v), = profile.items()
    if kind == "constant":
        return [f"{path}.constant={v * f!r}"]
    if kind == "sine":
        return [f"{path}.sine.amplitude={v['amplitude'] * f!r}", f"{path}.sine.offset={v['offset'] * f!r}"]
    if kind == "window":
        return _scaled(v["value"], f"{path}.window.value", f)
    return [x for i, p in enumerate(v) for x in _scaled(p, f"{path}.sum[{i}]", f)]


def acceleration_sets(sc: scenario.Scenario) -> list[str]:
    """Table 3 read as an acceleration in m/s² (eq. 34) instead of a force in N (eq. 1): the world-frame
    force becomes the plant's mass (nominal + Table 4 error) times the printed value. [] if no force."""
    mass = sc.cfg["vehicle"]["mass"] + sc.cfg["model_error"]["mass"]
    return [x for ax, prof in sc.cfg["disturbance"]["force"].items()
            for x in _scaled(prof, f"disturbance.force.{ax}", mass)]


def _variant(case: Case, label: str, sets: list[str], kinds: list[str], jobs: int,
             engine: engines.LocalEngine | None) -> Variant:
    sc = scenario.load(ROOT / case.scenario, sets)
    c = compare.run(sc, kinds, jobs, engine=engine, keep_every=KEEP)
    c.close()
    return Variant(label, c, claims_of(case.number, c))


def _over_seeds(case: Case, label: str, sets: list[str], kinds: list[str], n_seeds: int, jobs: int,
                engine: engines.LocalEngine | None) -> OverSeeds:
    sc = scenario.load(ROOT / case.scenario, sets)
    by_seed = seeds.fly_seeds(sc, kinds, list(range(1, n_seeds + 1)), jobs, SEED_PERTURB, engine)
    return OverSeeds(label, by_seed, {s: claims_of(case.number, c) for s, c in by_seed.items()})


def build(jobs: int, docs: Path, overrides: list[str] = (), tuned: Path = TUNED, kinds: list[str] | None = None,
          n_seeds: int = MIN_SEEDS) -> tuple[str, dict[int, compare.Comparison]]:
    """The report's text (the figures written to docs/figures/) and each case's seed-1 comparison."""
    kinds = list(kinds or PAPER)
    engine = engines.LocalEngine(jobs) if jobs > 1 else None
    try:
        return _build(jobs, docs, list(overrides), tuned, kinds, n_seeds, engine)
    finally:
        if engine is not None:
            engine.close()


def _build(jobs: int, docs: Path, overrides: list[str], tuned: Path, kinds: list[str], n_seeds: int,
           engine: engines.LocalEngine | None) -> tuple[str, dict[int, compare.Comparison]]:
    figdir = docs / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    results: dict[int, compare.Comparison] = {}
    sections, summary = [], []
    trained_on = training_files(tuned)  # the scenario files the equal-budget gains were tuned on
    for case in CASES:
        sc = scenario.load(ROOT / case.scenario, overrides)
        print(f"case {case.number}: {sc.name} ...", file=sys.stderr, flush=True)
        c = compare.run(sc, kinds, jobs, engine=engine)
        results[case.number] = c
        figs = compare.write_figures(c, figdir, prefix=f"{sc.name}_", engine=engine)
        for f in c.flights.values():  # the rows hold the metrics; keep the memory small
            f.log = f.log.decimated(100)
        claims = claims_of(case.number, c)
        v = verdict(claims)
        tsets = tuned_sets(sc, tuned, kinds)
        variants: dict[str, Variant] = {"paper": Variant("paper gains", c, claims)}
        if tsets:
            variants["tuned"] = _variant(case, "equal tuning budget", overrides + tsets, kinds, jobs, engine)
        accel = acceleration_sets(sc)
        if accel:
            variants["accel"] = _variant(case, "paper gains, Table 3 as m/s²", overrides + accel, kinds, jobs, engine)
            if tsets:
                variants["tuned_accel"] = _variant(case, "equal tuning budget, Table 3 as m/s²",
                                                   overrides + tsets + accel, kinds, jobs, engine)
        print(f"case {case.number}: {sc.name}, seeds 1-{n_seeds} ...", file=sys.stderr, flush=True)
        over = {"paper": _over_seeds(case, "paper gains", overrides, kinds, n_seeds, jobs, engine)}
        if tsets:
            over["tuned"] = _over_seeds(case, "equal tuning budget", overrides + tsets, kinds, n_seeds, jobs, engine)
        summary.append((case, sc, v, claims, variants, over))
        trained = (ROOT / case.scenario).resolve() in trained_on
        sections.append(_section(case, sc, c, claims, v, figs, docs, variants.get("tuned"), trained, over))
    print("sensitivity ...", file=sys.stderr, flush=True)
    sens = _sensitivity(engine, jobs, overrides)
    text = _document(summary, sections, sens, results, tuned, kinds, n_seeds, overrides, trained_on)
    return text, results


def default_docs() -> Path:
    """Where `qsmc report` writes without --docs: the repository's docs/ in a checkout; runs/report/ (below the
    current directory, as every command's default output) in an installed wheel, never into the package."""
    return resources.CHECKOUT / "docs" if resources.CHECKOUT else Path("runs") / "report"


def cmd_report(args) -> int:
    """``qsmc report`` (cli.py parses and checks the arguments): write docs/reproduction.md and its figures."""
    import time

    docs = Path(args.docs) if args.docs else default_docs()
    out = docs / "reproduction.md"
    t0 = time.perf_counter()
    text, _ = build(args.jobs, docs, args.overrides, kinds=args.kinds, n_seeds=args.seeds)  # writes the figures
    output.write_text(out, text)  # an OutputError leaves nothing under the file's name (exit 3)
    args.written = out
    print(f"wrote {out} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    readme = ROOT / "README.md"
    if resources.CHECKOUT and docs.resolve() == (ROOT / "docs").resolve() and readme.is_file():  # the repository's
        old = readme.read_text(encoding="utf-8")
        new = readme_with(old, text)
        if new != old:
            output.write_text(readme, new)
            print(f"wrote {readme} (its copy of the summary)", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m qsmc.report ARGS`` is ``qsmc report ARGS``."""
    from . import cli

    return cli.main(["report", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
