"""The reproduction report's cases and claims: each case of [Z25] Section 4 with the paper's words, and each claim
checked on the measured numbers (`qsmc report`, docs/reproduction.md).

Every verdict sentence is chosen by a check on a comparison's rows (`_case0` ... `_case3`): the text says
"TSMC crashed" only if it did, and otherwise says what happened instead. The claims are about the paper's
four controllers (`PAPER`, their `Entry.paper` flag) and are checked among them (`paper_view`); a verdict is
"reproduced" when every claim of the case holds, "partly" when at least half do. A case flown one more way
(`Variant`: equal-budget gains, Table 3 as an acceleration) or on seeds 1..N (`OverSeeds`) keeps its claims
beside its comparisons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import compare, seeds
from .controllers import registry

TRACK_RMSE = 0.02  # m: "tracks" in a noise-free case means RMSE |e_p| after the take-off below 2 cm
CHATTER_RATIO = 10.0  # "chatters" means a chattering index at least 10 times the smooth controllers'
RIPPLE_RATIO = 3.0  # ... and visible in the angles: a ripple at least 3 times the proposed controller's
WORSE_RATIO = 2.0  # "does not converge" / "oscillates": at least twice the proposed controller's value
VISIBLE = 0.01  # rad (0.6 deg): ... and at least this large, or no figure would show it
MIN_SEEDS = 10  # a verdict over seeds needs at least this many (issue 20)
SEED_PERTURB = 1e-9  # m: each seed also moves the start by this much (Cases 0-2 draw nothing from the seed)
PAPER = registry.paper_names()  # the controllers the paper's claims are about (their Entry.paper flag)


@dataclass
class Claim:
    text: str  # what is checked, in plain words
    holds: bool
    evidence: str  # the numbers


@dataclass
class Case:
    number: int
    scenario: str
    section: str
    quotes: tuple[str, ...]
    figures: str  # the paper's figures for this case


CASES = (
    Case(0, "scenarios/case0_hexagon_nofault.yaml", "4.1", (
        "All these control methods can achieve effective fault-free control of the quadrotor and accurate "
        "tracking of the desired trajectory.",
        "However, we find that the attitude angle responses of TSMC and BTSMC exist chattering vibration.",
    ), "Figs. 5-7"),
    Case(1, "scenarios/hexagon_fault.yaml", "4.2", (
        "But BTSMC and TSMC cannot process the sudden actuator faults. When the rotor fails, the quadrotor "
        "will crash.",
        "Notably, both TSMC and BTSMC lose control when t > 40 s, failing to track the desired trajectory.",
        "Compared to AIBS-ABFNITSMC, the proposed controller demonstrates superior performance in handling rotor "
        "failures and rapidly restores accurate tracking of the preset trajectory. As illustrated in Figures 11 "
        "and 12, the pitch and roll angles of AIBS-ABFNITSMC fail to converge to 0. The attitude angles, "
        "particularly the yaw angle, exhibit significant oscillation after t > 40 s.",
        "In contrast, the designed controller, when faced with failures and disturbances, avoids such issues. "
        "Attitude angles remain stable, with no buffeting, exhibiting superior performance.",
    ), "Figs. 8-12"),
    Case(2, "scenarios/spiral_fault.yaml", "4.3", (
        "As shown in Figures 13 and 14, the tracking performance of AIBS-ABFNITSMC is inferior to that of the "
        "proposed controller, requiring a longer recovery time in response to actuator failures.",
        "In contrast, the proposed controller tracks the desired trajectory and attitude more rapidly and "
        "accurately, proving its robustness and superiority.",
    ), "Figs. 13-17"),
    Case(3, "scenarios/hexagon_noise.yaml", "4.4", (
        "As shown in Figures 18 and 19, the proposed controller can accurately track trajectories in an "
        "environment with measurement noise.",
        "The yaw channel exhibits larger fluctuations; however, in Figure 21, the tracking error of the yaw "
        "angle can converge to 0.",
    ), "Figs. 18-21"),
)


def _f(v: float, digits: int = 4) -> str:
    if math.isnan(v):
        return "–"
    return "∞" if math.isinf(v) else f"{v:.{digits}f}"


def _mrad(v: float) -> str:
    return "– (crashed before)" if math.isnan(v) else f"{v * 1e3:.3g} mrad"


def _when(f: compare.Flight) -> str:
    if f.crashed:
        return f"crashed at t = {f.log.crash_time:.2f} s ({f.log.crash_reason})"
    if not math.isinf(f.row["lost_time"]):
        return f"lost control at t = {f.row['lost_time']:.2f} s (never crashed)"
    return "neither crashed nor lost control"


def _case0(c: compare.Comparison) -> list[Claim]:
    fl = c.flights
    out = []
    rows = []
    ok_all = True
    for k, f in fl.items():
        worst = max(f.row["rmse_pre"], f.row["rmse_post"])
        ok = not f.crashed and math.isinf(f.row["lost_time"]) and worst < TRACK_RMSE
        ok_all &= ok
        rows.append(f"{k} {_f(worst)} m")
    out.append(Claim(f"all four controllers track (no crash, RMSE ‖e_p‖ after 10 s below {TRACK_RMSE * 100:g} cm)",
                     ok_all, "worst RMSE of the two windows: " + ", ".join(rows)))
    smooth = max(fl["proposed"].row["chattering_index"], fl["aibs"].row["chattering_index"])
    for k in ("tsmc", "btsmc"):
        ci, rip, rip0 = fl[k].row["chattering_index"], fl[k].row["att_ripple"], fl["proposed"].row["att_ripple"]
        holds = ci >= CHATTER_RATIO * smooth
        visible = rip >= RIPPLE_RATIO * rip0
        out.append(Claim(
            f"{k.upper()} chatters: its commanded moments switch (chattering index ≥ {CHATTER_RATIO:g}× that of "
            "the proposed and AIBS controllers)", holds,
            f"chattering index {ci:.3g} N m/s vs {smooth:.3g} N m/s; in the angles themselves the roll/pitch "
            f"ripple above ~5 Hz is {rip * 1e3:.3g} mrad RMS vs {rip0 * 1e3:.3g} mrad for the proposed controller "
            f"({rip / rip0:.3g}×: {'the chattering shows in the attitude itself' if visible else 'it hardly shows in the angles'})"))
    return out


def _case1(c: compare.Comparison) -> list[Claim]:
    fl = c.flights
    p, a = fl["proposed"], fl["aibs"]
    out = []
    for k in ("tsmc", "btsmc"):
        f = fl[k]
        crashed = f.crashed and f.log.crash_time > c.onset
        lost = not math.isinf(f.row["lost_time"]) and f.row["lost_time"] > c.onset
        out.append(Claim(f"{k.upper()} crashes after the fault", crashed, f"{k}: {_when(f)}"))
        out.append(Claim(f"{k.upper()} loses control after the fault (‖e_p‖ > {c.settings.lost_band:g} m "
                         "or a crash)", lost or crashed,
                         f"{k}: {_when(f)}; max ‖e_p‖ after the fault {_f(f.row['max_post'])} m, RMSE "
                         f"{_f(f.row['rmse_post'])} m"))
    out.append(Claim("AIBS-ABFNITSMC keeps tracking after the fault", not a.crashed and math.isinf(a.row["lost_time"]),
                     f"aibs: {_when(a)}; RMSE ‖e_p‖ after the fault {_f(a.row['rmse_post'])} m"))
    rp_a = max(a.row["rmse_roll_end"], a.row["rmse_pitch_end"])
    rp_p = max(p.row["rmse_roll_end"], p.row["rmse_pitch_end"])
    out.append(Claim(f"AIBS-ABFNITSMC's roll and pitch do not converge (RMS error in the last 10 s ≥ {WORSE_RATIO:g}× "
                     f"the proposed controller's and ≥ {VISIBLE:g} rad)", rp_a >= WORSE_RATIO * rp_p and rp_a >= VISIBLE,
                     f"worst of roll/pitch RMSE error, last 10 s: aibs {_mrad(rp_a)}, proposed {_mrad(rp_p)}"))
    out.append(Claim(f"AIBS-ABFNITSMC's yaw oscillates after the fault (std ≥ {WORSE_RATIO:g}× the proposed "
                     f"controller's and ≥ {VISIBLE:g} rad)",
                     a.row["std_yaw_post"] >= WORSE_RATIO * p.row["std_yaw_post"] and a.row["std_yaw_post"] >= VISIBLE,
                     f"std of the yaw error from 45 s: aibs {_mrad(a.row['std_yaw_post'])}, proposed "
                     f"{_mrad(p.row['std_yaw_post'])}"))
    better = [k for k in fl if k != "proposed" and p.row["rmse_post"] < fl[k].row["rmse_post"]]
    worse = [k for k in fl if k != "proposed" and k not in better]
    out.append(Claim("the proposed controller tracks best after the fault (lowest RMSE ‖e_p‖ for t ≥ 40 s)",
                     not worse, "RMSE ‖e_p‖ after the fault: " + ", ".join(f"{k} {_f(f.row['rmse_post'])} m"
                                                                         for k, f in fl.items())
                     + (f"; lower than the proposed: {', '.join(worse)}" if worse else "")))
    out.append(Claim("the proposed controller recovers faster than AIBS-ABFNITSMC", _faster(p, a),
                     f"recovery ({_band(c)}): proposed "
                     f"{_rec(p)}, aibs {_rec(a)}"))
    ci = ", ".join(f"{k} {f.row['chattering_index']:.3g}" for k, f in fl.items()) + " N m/s"
    switching = min(fl["tsmc"].row["chattering_index"], fl["btsmc"].row["chattering_index"])
    out.append(Claim(f"the proposed controller does not chatter (chattering index ≤ 1/{CHATTER_RATIO:g} of TSMC's and "
                     "BTSMC's, the Case 0 criterion)", p.row["chattering_index"] * CHATTER_RATIO <= switching,
                     "chattering index: " + ci))
    lowest = min(fl, key=lambda k: fl[k].row["chattering_index"])
    out.append(Claim("it chatters least of the four (\"Compared with other controllers, STATSMC-STABATSMC can "
                     "suppress buffeting effectively\")", lowest == "proposed",
                     f"lowest chattering index: {lowest}; " + ci))
    return out


def _band(c: compare.Comparison) -> str:
    st = c.settings
    return f"‖e_p‖ stays below {st.recovery_band:g} m to the end, for at least {st.recovery_hold:g} s"


def _rec(f: compare.Flight) -> str:
    v = f.row["recovery_time"]
    return ("crashed" if f.crashed else "not recovered") if math.isinf(v) else f"{v:.2f} s"


def _faster(p: compare.Flight, a: compare.Flight) -> bool:
    return p.row["recovery_time"] < a.row["recovery_time"]


def _case2(c: compare.Comparison) -> list[Claim]:
    p, a = c.flights["proposed"], c.flights["aibs"]
    return [
        Claim("AIBS-ABFNITSMC needs a longer recovery than the proposed controller", _faster(p, a),
              f"recovery ({_band(c)}): proposed {_rec(p)}, "
              f"aibs {_rec(a)}"),
        Claim("the proposed controller tracks the position better after the fault", p.row["rmse_post"] < a.row["rmse_post"],
              f"RMSE ‖e_p‖ after the fault: proposed {_f(p.row['rmse_post'])} m, aibs {_f(a.row['rmse_post'])} m; "
              f"max: proposed {_f(p.row['max_post'])} m, aibs {_f(a.row['max_post'])} m"),
        Claim("the proposed controller tracks the attitude better", p.row["rmse_att"] < a.row["rmse_att"],
              f"RMSE attitude error t ≥ 10 s: proposed {_f(p.row['rmse_att'])} rad, aibs {_f(a.row['rmse_att'])} rad"),
    ]


def _case3(c: compare.Comparison) -> list[Claim]:
    p = c.flights["proposed"]
    worst = max(p.row["rmse_pre"], p.row["rmse_post"])
    ok = not p.crashed and math.isinf(p.row["lost_time"])
    claims = [
        Claim("the proposed controller keeps tracking under attitude measurement noise (no crash, never "
              f"‖e_p‖ > {c.settings.lost_band:g} m)", ok,
              f"proposed: {_when(p)}; RMSE ‖e_p‖ after 10 s {_f(worst)} m (the noise-free Case 0 gives about "
              "2 mm; the noise's 0.1 rad mean on roll and pitch is a bias the position loop must integrate away)"),
        Claim("its yaw error converges (the yaw error the controller sees, last 10 s, below 0.02 rad RMS)",
              p.row["rmse_yaw_meas_end"] < 0.02,
              f"yaw error seen by the controller (measured − reference), last 10 s: "
              f"{p.row['rmse_yaw_meas_end'] * 1e3:.3g} mrad RMS; the true yaw error over the same time: "
              f"{p.row['rmse_yaw_end'] * 1e3:.3g} mrad RMS (the controller tracks the noisy measurement, so the "
              "true yaw carries the injected 0.1 rad sine)"),
        Claim("its true yaw error converges too (true − reference, last 10 s, below 0.02 rad RMS)",
              p.row["rmse_yaw_end"] < 0.02,
              f"true yaw error, last 10 s: {p.row['rmse_yaw_end'] * 1e3:.3g} mrad RMS"),
    ]
    return claims


VERDICTS = {0: _case0, 1: _case1, 2: _case2, 3: _case3}


def verdict(claims: list[Claim]) -> str:
    """reproduced: every claim holds; partly: at least half do; not reproduced: fewer than half."""
    n = sum(c.holds for c in claims)
    return "reproduced" if n == len(claims) else "partly reproduced" if 2 * n >= len(claims) else "not reproduced"


def paper_view(c: compare.Comparison) -> compare.Comparison:
    """`c` with the paper's four controllers only: the claims ("best of the four") are checked among them."""
    return compare.Comparison(c.scenario, {k: c.flights[k] for k in PAPER if k in c.flights})


def claims_of(number: int, c: compare.Comparison) -> list[Claim]:
    return VERDICTS[number](paper_view(c))


@dataclass
class Variant:
    """One way of flying a case, beside the paper-gains comparison: its comparison and claims."""

    label: str
    comparison: compare.Comparison
    claims: list[Claim]


@dataclass
class OverSeeds:
    """One way of flying a case on seeds 1..N: each seed's comparison (rows only) and claims."""

    label: str
    by_seed: dict[int, compare.Comparison]
    claims: dict[int, list[Claim]]

    @property
    def seeds(self) -> list[int]:
        return list(self.by_seed)

    @property
    def n(self) -> int:
        return len(self.by_seed)

    def count(self, v: str) -> int:
        """Seeds whose case verdict is `v`."""
        return sum(verdict(cl) == v for cl in self.claims.values())

    def held(self, i: int) -> int:
        """Seeds on which claim `i` holds."""
        return sum(cl[i].holds for cl in self.claims.values())

    def summary(self) -> list[dict]:
        sc = next(iter(self.by_seed.values())).scenario
        return seeds.summary_rows(seeds.SeedComparison(sc, self.seeds, SEED_PERTURB, self.by_seed))
