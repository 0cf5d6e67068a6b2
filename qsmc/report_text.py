"""The reproduction report's document: docs/reproduction.md's sections (each case with its tables, figures, claims
and verdicts on seed 1 and over the seeds; the summary, seeds, equal-budget, acceleration and sensitivity
sections) and the README's copy of its summary, written from what `report` flew.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from . import compare, resources, scenario, seeds
from .controllers import registry
from .report_claims import (
    MIN_SEEDS, PAPER, SEED_PERTURB, Case, Claim, OverSeeds, Variant, _f, _when, paper_view, verdict,
)

def _rel(path: Path, start: Path) -> str:
    return os.path.relpath(path, start).replace(os.sep, "/")


def seeds_verdict(o: OverSeeds) -> str:
    """ "reproduced in k of N seeds", with how the other seeds went."""
    k = o.count("reproduced")
    rest = [f"{v} in {o.count(v)}" for v in ("partly reproduced", "not reproduced") if o.count(v)]
    return f"reproduced in {k} of {o.n} seeds" + (f" ({', '.join(rest)})" if rest else "")


def _seeds_block(claims: list[Claim], over: dict[str, OverSeeds]) -> list[str]:
    """The case over seeds 1..N: each claim in k of N seeds, the verdict in k of N, success rates."""
    p, t = over["paper"], over.get("tuned")
    n = p.n
    lines = [f"Over seeds 1–{n} (seed s: `seed: s` and the start moved by {SEED_PERTURB:g} m in a direction drawn "
             "from s, [Seeds](#seeds)), the same seeds for every controller:", ""]
    head = "| claim | paper gains: holds in |" + (" equal tuning budget: holds in |" if t else "")
    lines += [head, "|---|---:|" + ("---:|" if t else "")]
    for i, cl in enumerate(claims):
        lines.append(f"| {cl.text} | {p.held(i)} of {n} |" + (f" {t.held(i)} of {n} |" if t else ""))
    lines += ["", "| controller | success, paper gains (95 % Wilson) | RMSE ‖e_p‖ after the onset, paper gains, "
              "median [quartiles] [m] |" + (" success, equal tuning budget | RMSE after the onset, equal tuning "
                                              "budget [m] |" if t else ""),
              "|---|---|---|" + ("---|---|" if t else "")]
    rows_t = {x["controller"]: x for x in t.summary()} if t else {}
    for x in p.summary():
        cells = [_success(x), seeds._cell(x["rmse_post"])]
        if t:
            y = rows_t[x["controller"]]
            cells += [_success(y), seeds._cell(y["rmse_post"])]
        lines.append(f"| {x['controller']} | " + " | ".join(cells) + " |")
    lines += ["", f"**Over seeds, paper gains: {seeds_verdict(p)}.**"
              + (f" **Equal tuning budget: {seeds_verdict(t)}.**" if t else ""), ""]
    return lines


def _success(x: dict) -> str:
    lo, hi = x["wilson"]
    return f"{x['success']}/{x['n']} [{lo:.2f}, {hi:.2f}]"


def _section(case: Case, sc: scenario.Scenario, c: compare.Comparison, claims: list[Claim], v: str,
             figs: list[Path], docs: Path, tuned: Variant | None = None, trained: bool = False,
             over: dict[str, OverSeeds] | None = None) -> str:
    desc = sc.cfg["description"] or sc.name
    lines = [f"## {desc if desc.startswith(f'Case {case.number}') else f'Case {case.number}: {desc}'}", ""]
    lines.append(f"The paper, Section {case.section} ({case.figures}):")
    lines.append("")
    for q in case.quotes:
        lines.append(f"> {q}")
        lines.append(">")
    lines[-1] = ""
    n = over["paper"].n if over else MIN_SEEDS
    lines += ["Check it (seed 1, then over the seeds):", "", "```bash", f"qsmc compare {case.scenario}",
              f"qsmc compare {case.scenario} --seeds {n} --perturb {SEED_PERTURB:g}", "```", ""]
    lines += [compare.table_markdown(c), ""]
    if c.results:
        n_fail = sum(not r.passed for _, r in c.results)
        lines.append(f"Scenario assertions (`qsmc compare` exits {1 if n_fail else 0}): "
                     f"{len(c.results) - n_fail} pass, {n_fail} fail.")
        lines.append("")
        for who, r in c.results:
            lines.append(f"- {'PASS' if r.passed else '**FAIL**'} {who + ': ' if who != 'compare' else ''}"
                         f"{r.text.replace('|', '/')}")
        lines.append("")
    if figs:
        by = {p.stem.removeprefix(f"{sc.name}_"): p for p in figs}
        for key, cap in (("position_error", "Position error (cf. the paper's position-error figure)"),
                         ("attitude_error", "Attitude error"), ("attitude", "Attitude and references")):
            if key in by:
                lines += [f"![{cap}]({_rel(by[key], docs)})", ""]
        others = [f"[{k.replace('_', ' ')}]({_rel(p, docs)})" for k, p in by.items()
                  if k not in ("position_error", "attitude_error", "attitude")]
        if others:
            lines += ["More figures: " + ", ".join(others) + ".", ""]
    yes = lambda h: "yes" if h else "**no**"  # noqa: E731
    if tuned is None:
        lines += ["| claim | paper gains | measured |", "|---|---|---|"]
        for cl in claims:
            lines.append(f"| {cl.text} | {yes(cl.holds)} | {cl.evidence.replace('|', '/')} |")
    else:
        lines += ["With the equal-budget gains (`tuned/`, every controller tuned alike on the training set; "
                  "see [Equal tuning budget](#equal-tuning-budget)):", "", compare.table_markdown(tuned.comparison), ""]
        lines += ["| claim | paper gains | equal tuning budget | measured, paper gains | measured, equal tuning budget |",
                  "|---|---|---|---|---|"]
        for cl, ct in zip(claims, tuned.claims):
            lines.append(f"| {cl.text} | {yes(cl.holds)} | {yes(ct.holds)} | {cl.evidence.replace('|', '/')} | "
                         f"{ct.evidence.replace('|', '/')} |")
    lines += ["", f"**Verdict, paper gains (seed 1): {v}.** {_why(case.number, claims, paper_view(c))}", ""]
    if tuned is not None:
        tv = verdict(tuned.claims)
        moved = [(cl.text, cl.holds, ct.holds) for cl, ct in zip(claims, tuned.claims) if cl.holds != ct.holds]
        text = "; ".join(f"{t} ({'now holds' if now else 'no longer holds'})" for t, _, now in moved)
        lines += [f"**Verdict, equal tuning budget (seed 1): {tv}** ({sum(x.holds for x in tuned.claims)} of {len(claims)} "
                  f"claims hold). " + (f"Changed from the paper gains: {text}." if moved else
                                       "No claim changes from the paper gains.")
                  + (f" Case {case.number} is in the training set (`tuned/train.yaml`), so this verdict is not on "
                     "held-out data." if trained else " This case is held out: no training flight has its faults "
                     "or noise."), ""]
    if over:
        lines += _seeds_block(claims, over)
    return "\n".join(lines)


def _why(number: int, claims: list[Claim], c: compare.Comparison) -> str:
    held = [cl.text for cl in claims if cl.holds]
    failed = [cl.text for cl in claims if not cl.holds]
    parts = []
    if held:
        parts.append("Holds: " + "; ".join(held) + ".")
    if failed:
        parts.append("Does not hold: " + "; ".join(failed) + ".")
    fl = c.flights
    if number == 1:
        tsmc, btsmc = fl["tsmc"], fl["btsmc"]
        if not tsmc.crashed and not btsmc.crashed:
            parts.append("Neither TSMC nor BTSMC crashes in qsmc's physics with their Case-0 gains; their gains were "
                         "not retuned to make them crash (see the sensitivity study below for softer gains).")
        beat = [k for k in ("tsmc", "btsmc", "aibs") if fl[k].row["rmse_post"] < fl["proposed"].row["rmse_post"]]
        if beat:
            parts.append(f"After the fault, {', '.join(k.upper() for k in beat)} track{'s' if len(beat) == 1 else ''} "
                         "with a lower RMSE than the proposed controller.")
        off = max(abs(tsmc.row["mean_roll_end"]), abs(tsmc.row["mean_pitch_end"]))
        if not tsmc.crashed and off > 0.005:
            parts.append(f"TSMC has no integral action: in the last 10 s it holds roll/pitch with a steady offset "
                         f"of {off * 1e3:.3g} mrad from its reference, which its stiff attitude gain keeps small.")
        elif not tsmc.crashed:
            parts.append("TSMC has no integral action, but its stiff attitude gain (k of the NTSM reaching law) "
                         f"keeps the steady attitude offset under the fault below 5 mrad ({off * 1e3:.3g} mrad).")
        if fl["proposed"].row["rmse_pre"] > max(f.row["rmse_pre"] for k, f in fl.items() if k != "proposed"):
            parts.append("Before the fault the proposed controller already has the largest error: its x/y loop "
                         "(Table 2 gains, K = 1, η = 1) follows the 2 rad/s Table 3 disturbance with about "
                         "±0.15 m, which the baselines' stiffer loops reject.")
    if number == 3:
        p = fl["proposed"]
        parts.append(f"The paper says \"accurately\"; the proposed controller's RMSE ‖e_p‖ after 10 s is "
                     f"{_f(max(p.row['rmse_pre'], p.row['rmse_post']))} m here, against about 0.002 m without noise "
                     "(Case 0); the paper does not say whether its yaw-error figure shows the measured or the true "
                     "error, so both are checked.")
        for k, f in fl.items():
            if f.row["saturation_fraction"] > 0.5:
                parts.append(f"Not a claim of the paper, but visible in the table: under the noise {k.upper()}'s "
                             f"switching terms keep the allocator saturated {100 * f.row['saturation_fraction']:.0f} % "
                             "of the time.")
    if number == 0 and any(cl.holds for cl in claims[1:]):
        parts.append("The chattering comes from the sgn switching terms that TSMC (eq. 21) and BTSMC use; with "
                     "a boundary layer instead it all but disappears (sensitivity study, `boundary` rows).")
    return " ".join(parts)


def command(kinds: list[str], n_seeds: int, overrides: list[str] = ()) -> str:
    """The command that regenerates this report as it was made: with the --set items that a flown controller
    needs to fly at all (its own keys, e.g. a policy's compare.gains.policy.path)."""
    extra = [] if list(kinds) == list(PAPER) else [f"--controllers {','.join(kinds)}"]
    extra += [] if n_seeds == MIN_SEEDS else [f"--seeds {n_seeds}"]
    for o in overrides:
        key = o.split("=", 1)[0].strip().split(".")
        if len(key) == 4 and key[:2] == ["compare", "gains"] and key[2] in kinds \
                and key[3] in registry.get(key[2]).options:
            extra.append(f"--set {o}")
    return " ".join(["qsmc report", *extra])


def _document(summary, sections, sens, results, tuned: Path = resources.TUNED, kinds: list[str] = PAPER,
              n_seeds: int = MIN_SEEDS, overrides: list[str] = (), trained_on: set[Path] = frozenset()) -> str:
    import mujoco

    cmd = command(kinds, n_seeds, overrides)
    others = [k for k in kinds if k not in PAPER]
    head = [
        "# Reproduction of Zhang et al., Drones 2025, 9, 82, Section 4 (Cases 0–3)",
        "",
        f"<!-- Generated by `{cmd}`; do not edit by hand. -->",
        "",
        "This page checks each claim of the paper's comparison (Section 4) against qsmc's MuJoCo physics. Every "
        f"table, figure and verdict below is produced by `{cmd}` from the shipped scenarios; the "
        "verdict sentences are chosen by checks on the measured numbers (`qsmc/report.py`). Regenerate with",
        "",
        "```bash",
        f"{cmd:<32} # a few minutes on 2 cores; rewrites this file and docs/figures/",
        "```",
        "",
        f"Physics: MuJoCo {mujoco.__version__}, 1 kHz Euler, controller at 1 kHz. The tables, figures and the "
        "\"seed 1\" verdicts are the shipped scenarios as they are (seed 1); every verdict is then restated over "
        f"seeds 1–{n_seeds} ([Seeds](#seeds)). "
        "Controllers: **proposed** = STATSMC-STABATSMC ([controllers.md](controllers.md)); **tsmc**, **btsmc**, "
        "**aibs** = the baselines ([baselines.md](baselines.md)). **AIBS-ABFNITSMC is a reconstruction** from "
        "the published structure of Jiao et al., Drones 2024, 8, 67 (its full text was not available); its "
        "results say how a controller of that structure behaves, not how Jiao et al.'s exact law does. The "
        "baselines' gains are not in the paper: qsmc chose them on Case 0 only (no fault), by a documented "
        "grid search (`scripts/tune_baselines.py`), and did not retune them for Cases 1–3. The proposed "
        "controller flies [Z25] Table 2's gains plus qsmc's K1 = 20 s⁻¹ (the backstepping gain of eq. 45, which "
        "Table 2 does not print); **K1 = 20 was chosen while looking at Case 1**, so the \"paper gains\" "
        "verdicts of the proposed controller are not blind to the cases they judge. The tuning effort is thus "
        "unequal; the [equal tuning budget](#equal-tuning-budget) verdicts beside every claim remove that."
        + (f" Also flown, beside the paper's four (the claims are checked among the four only): "
           f"{', '.join(f'**{k}** = {registry.get(k).title}' for k in others)}; with its registered gains in both "
           "columns unless `tuned/` has a gains file for it." if others else ""),
        "",
        "Columns, on the windows `qsmc run` names the same way (`metrics.spans`): RMSE and max of ‖p − p_ref‖ "
        "pre-fault (from 10 s, after the take-off from the origin, to the onset) and post-fault (from the onset); "
        "attitude RMSE (all three angles) while tracking (from 10 s); crash (floor contact, tilt > 80° or "
        "divergence); lost control (first time ‖e_p‖ exceeds the band after 10 s, or the crash); recovery (time "
        "after the onset from which ‖e_p‖ stays below the band to the end, for at least the hold time, else "
        "not recovered); effort ∫Σω² dt; chattering index (total variation "
        "of the commanded moments per second, from 10 s); share of control steps with the allocator saturated.",
        "",
        "## Summary",
        "",
        f"| case | scenario | paper gains, seed 1 | equal tuning budget, seed 1 | paper gains, seeds 1–{n_seeds} "
        f"| equal tuning budget, seeds 1–{n_seeds} |",
        "|---|---|---|---|---|---|",
    ]
    for case, sc, v, claims, variants, over in summary:
        t = variants.get("tuned")
        tcell = f"**{verdict(t.claims)}** ({sum(c.holds for c in t.claims)} of {len(t.claims)})" if t else "– (no tuned/)"
        if t and (resources.ROOT / case.scenario).resolve() in trained_on:
            tcell += ", trained on"
        ot = over.get("tuned")
        head.append(f"| {case.number} | `{case.scenario}` | **{v}** ({sum(c.holds for c in claims)} of {len(claims)}) "
                    f"| {tcell} | {seeds_verdict(over['paper'])} | {seeds_verdict(ot) if ot else '–'} |")
    head += ["", "(n of m: the claims that hold on seed 1; \"in k of N seeds\": the seeds on which the case's "
             "verdict is \"reproduced\", i.e. every claim holds.)", ""]
    tail = _seeds_section(summary, n_seeds) + _equal_budget_section(summary, tuned) + _acceleration_section(summary)
    sens_lines = [
        "## Sensitivity of the verdicts to the baselines' gains",
        "",
        "Case 0 has no fault and no disturbance, so it barely constrains the gains that decide Case 1. Each row "
        "changes one gain of one controller from its default and flies Case 0 and Case 1 again. The last row "
        "gives the proposed controller a stiffer x/y loop than [Z25] Table 2 does: it tells whether the "
        "proposed controller's Case 1 numbers come from its structure or from its gains.",
        "",
        "| controller | gain | value | Case 0 RMSE ‖e_p‖ t ≥ 10 s [m] | Case 0 chattering [N m/s] | "
        "Case 1 RMSE ‖e_p‖ after fault [m] | Case 1 max ‖e_p‖ after fault [m] | Case 1 outcome |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for kind, name, v, f0, f1 in sens:
        r0 = math.sqrt((30.0 * f0.row["rmse_pre"] ** 2 + 40.0 * f0.row["rmse_post"] ** 2) / 70.0)
        sens_lines.append(f"| {kind} | `{name}` | {v} | {_f(r0)} | {f0.row['chattering_index']:.3g} | "
                          f"{_f(f1.row['rmse_post'])}{'†' if f1.crashed else ''} | {_f(f1.row['max_post'])}"
                          f"{'†' if f1.crashed else ''} | {_when(f1)} |")
    d = {k: results[1].flights[k] for k in results[1].flights}
    sens_lines += ["", "Defaults (from the main Case 1 table): " + "; ".join(
        f"{k}: RMSE after fault {_f(f.row['rmse_post'])} m, {_when(f)}" for k, f in d.items()) + ".",
        "", "† over the part flown before the crash.", "", *_sens_summary(sens, d), ""]
    return "\n".join(head + sections + tail + sens_lines)


def _seeds_section(summary, n_seeds: int) -> list[str]:
    """How the verdicts over seeds are made, and how far they move from seed 1's."""
    out = ["## Seeds", "",
           f"Each case is flown again on seeds 1–{n_seeds} (`qsmc.seeds`, as `qsmc compare SCENARIO --seeds "
           f"{n_seeds} --perturb {SEED_PERTURB:g}` flies it), with both sets of gains. Seed s sets `seed: s`, which "
           "draws the attitude noise of Case 3, and moves the initial position by "
           f"{SEED_PERTURB:g} m in the x-y plane in a direction drawn from s: Cases 0–2 draw nothing from the seed, so "
           "without the move their seeds would fly one flight ten times. A claim that holds on seed 1 but not on "
           "every seed depends on round-off-sized differences (chattering and switching laws are chaotic), so "
           "the verdict over seeds is the one to quote. Every controller flies the same seeds; the claims and "
           "the verdict are checked on each seed as on seed 1. Success: neither crashed nor lost control; 95 % "
           "Wilson intervals; quartiles are empirical (a crash inside the window counts as +inf).", "",
           "| case | gains | seed 1 | seeds: reproduced | partly | not | claims whose count is neither 0 nor N |",
           "|---|---|---|---:|---:|---:|---|"]
    for case, sc, v, claims, variants, over in summary:
        for key, label in (("paper", "paper gains"), ("tuned", "equal tuning budget")):
            o = over.get(key)
            if o is None:
                continue
            first = variants[key].claims if key in variants else claims
            split = [f"{cl.text} ({o.held(i)} of {o.n})" for i, cl in enumerate(first) if 0 < o.held(i) < o.n]
            out.append(f"| {case.number} | {label} | {verdict(first)} | {o.count('reproduced')} | "
                       f"{o.count('partly reproduced')} | {o.count('not reproduced')} | {'; '.join(split) or 'none'} |")
    out.append("")
    return out


def _equal_budget_section(summary, tuned: Path) -> list[str]:
    import json

    out = ["## Equal tuning budget", ""]
    studies = {}
    for kind in registry.paper_names():
        p = tuned / f"{kind}.summary.json"
        if p.is_file():
            studies[kind] = json.loads(p.read_text(encoding="utf-8"))
    if not studies:
        return out + ["No tuned gains under `tuned/`: run `PYTHONPATH=. python scripts/equal_budget.py`.", ""]
    any_s = next(iter(studies.values()))
    out += [
        "Every controller is tuned by `qsmc tune` ([tuning.md](tuning.md)) with the same budget, "
        f"{any_s['trials']} trials of seeded TPE (sampler seed {any_s['sampler_seed']}, batches of "
        f"{any_s['batch']}), over the ranges its registry entry declares for its gains "
        "([controllers.md](controllers.md)), on the same training set, `tuned/train.yaml`: "
        f"{'; '.join(any_s['training_flights'])} — Case 0 and the hexagon with the Table 3 disturbance (its "
        "phase on x and y drawn from each seed) and the Table 4 model error, **without any Table 5 fault and "
        "without noise**. The objective is the mean over the training flights of the RMSE of ‖e_p‖ after 10 s, a "
        "crash or lost control costing 1 m plus the share of the flight not flown in control. No study starts "
        "from a controller's current gains. Cases 1–3 are held out: `qsmc tune` refuses a held-out scenario "
        "that is a training file or flies a training flight. The gains and each study's summary are in `tuned/`.",
        "",
        "| controller | trials | best objective [m] | today's gains on the training set [m] | best trial |",
        "|---|---:|---:|---:|---:|",
    ]
    for kind, st in studies.items():
        d = st.get("defaults_value")
        out.append(f"| {kind} | {st['trials']} | {st['best_value']:.5f} | {'–' if d is None else f'{d:.5f}'} | "
                   f"{st['best_trial']} |")
    out += ["", "Each study's gains: [tuned/README.md](../tuned/README.md); how long the protocol took: "
            "[tuning.md](tuning.md#how-long-it-takes)."]
    if (resources.ROOT / "docs" / "fault_envelope_tuned.md").is_file():
        out += ["", "The fault envelope (a constant drop on rotor 1 from 0 to −700 rad/s × onset × seed, all held "
                "out) flown with both gain sets: [fault_envelope_tuned.md](fault_envelope_tuned.md)."]
    missing = [k for k in registry.paper_names() if k not in studies]
    if missing:
        out += ["", f"**No tuned gains for {', '.join(missing)}**: they fly their paper gains in the \"equal tuning "
                "budget\" columns, so those columns are not an equal-budget comparison."]
    trials = {st["trials"] for st in studies.values()}
    if len(trials) > 1:
        out += ["", f"**The budgets differ ({', '.join(map(str, sorted(trials)))} trials): the comparison is not "
                "equal-budget.**"]
    worse = [k for k, st in studies.items() if st.get("defaults_value") is not None and st["best_value"] > st["defaults_value"]]
    if worse:
        out += ["", f"On the training set the budget found gains worse than today's for {', '.join(worse)}: "
                "their hand-chosen (grid-searched) gains carry more tuning effort than the budget gives."]
    out += ["", "Verdicts with these gains, beside the paper gains' (per claim in each case above):", "",
            "| case | paper gains | equal tuning budget | claims that change |", "|---|---|---|---|"]
    for case, sc, v, claims, variants, _ in summary:
        t = variants.get("tuned")
        if t is None:
            continue
        moved = [f"{cl.text}: {'no → yes' if ct.holds else 'yes → no'}" for cl, ct in zip(claims, t.claims)
                 if cl.holds != ct.holds]
        out.append(f"| {case.number} | {v} | {verdict(t.claims)} | {'; '.join(moved) or 'none'} |")
    out.append("")
    return out


def _acceleration_section(summary) -> list[str]:
    out = ["## Table 3 as an acceleration (eq. 34) instead of a force (eq. 1)", "",
           "[Z25] Table 3 prints the disturbance as 0.1 sin(2t) and 0.2 sin(2t) without a unit. Eq. 1 adds it to "
           "the forces (N), eq. 34 to the accelerations (m/s²). qsmc reads it as a force; here every case with the "
           "disturbance is flown again with the force set to the plant's mass (0.41 + 0.0265 kg) times the printed "
           "value, i.e. the printed value as an acceleration (a disturbance 0.44 times as large).", "",
           "| case | gains | verdict, force [N] | verdict, acceleration [m/s²] | proposed RMSE ‖e_p‖ before the fault, "
           "force → acceleration [m] | claims that change |", "|---|---|---|---|---:|---|"]
    changed = verdicts = False
    for case, sc, v, claims, variants, _ in summary:
        for base_key, acc_key, label in (("paper", "accel", "paper gains"), ("tuned", "tuned_accel", "equal tuning budget")):
            acc = variants.get(acc_key)
            if acc is None:
                continue
            bclaims = variants[base_key].claims
            moved = [f"{a.text}: {'no → yes' if x.holds else 'yes → no'}" for a, x in zip(bclaims, acc.claims)
                     if a.holds != x.holds]
            changed |= bool(moved)
            verdicts |= verdict(bclaims) != verdict(acc.claims)
            pre = acc.comparison.flights["proposed"].row["rmse_pre"]
            before = variants[base_key].comparison.flights["proposed"].row["rmse_pre"]
            out.append(f"| {case.number} | {label} | {verdict(bclaims)} | {verdict(acc.claims)} | "
                       f"{_f(before)} → {_f(pre)} | {'; '.join(moved) or 'none'} |")
    if verdicts:
        word = "**The reading changes a case's verdict** (rows above)."
    elif changed:
        word = ("**The reading changes no case's verdict, but it changes single claims** (last column); the "
                "proposed controller's pre-fault error shrinks with the disturbance, as the RMSE column shows.")
    else:
        word = "**The reading changes no claim and no verdict** in any case, with either set of gains."
    out += ["", word + " Case 0 has no disturbance and is not affected.", ""]
    return out


def _sens_summary(sens, defaults: dict[str, compare.Flight]) -> list[str]:
    """Plain sentences on what the sensitivity rows show, chosen by the numbers."""
    out = []
    for kind in ("tsmc", "btsmc", "aibs"):
        rows = [(g, v, f1) for k, g, v, _, f1 in sens if k == kind]
        if not rows:
            continue
        bad = [f"`{g}` = {v}" for g, v, f1 in rows if f1.crashed or not math.isinf(f1.row["lost_time"])]
        base = defaults.get(kind)
        base_bad = base is not None and (base.crashed or not math.isinf(base.row["lost_time"]))
        if not bad and not base_bad:
            out.append(f"- {kind.upper()}: with every gain tried (and the default), it neither crashes nor loses "
                       "control in Case 1.")
        else:
            out.append(f"- {kind.upper()}: loses control or crashes in Case 1 with "
                       + ", ".join(bad + (["the default gains"] if base_bad else [])) + "; not with the others tried.")
    prop = [(g, v, f0, f1) for k, g, v, f0, f1 in sens if k == "proposed"]
    if prop and "proposed" in defaults:
        g, v, f0, f1 = prop[0]
        b = defaults["proposed"].row["rmse_post"]
        out.append(f"- The proposed controller with `{g}` = {v}: Case 1 RMSE ‖e_p‖ after the fault {_f(f1.row['rmse_post'])} m "
                   f"instead of {_f(b)} m with the Table 2 gains"
                   + (" — its weaker showing in Case 1 is a matter of the paper's x/y gains, not of its structure."
                      if f1.row["rmse_post"] < 0.5 * b else "."))
    return out


README_BEGIN = "<!-- the summary of docs/reproduction.md, copied by `qsmc report`; do not edit by hand -->"
README_END = "<!-- end of the copied summary -->"


def summary_table(text: str) -> str:
    """The Summary table of a generated reproduction.md, with its caption line."""
    part = text.split("\n## Summary\n", 1)[1].split("\n## ", 1)[0].strip("\n")
    return part


def readme_with(readme: str, reproduction: str) -> str:
    """`readme` with the block between README_BEGIN and README_END replaced by `reproduction`'s Summary
    table (the README quotes the report; `qsmc report` keeps it so). Unchanged if it has no such block."""
    if README_BEGIN not in readme or README_END not in readme:
        return readme
    head, rest = readme.split(README_BEGIN, 1)
    _, tail = rest.split(README_END, 1)
    return f"{head}{README_BEGIN}\n{summary_table(reproduction)}\n{README_END}{tail}"
