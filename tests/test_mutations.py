"""Property: however a valid scenario is mangled, qsmc never shows a traceback.

Random mutations of tests/bad_scenarios/base.yaml (keys dropped or misspelt, values swapped for other
types, numbers negated, zeroed, made NaN, inf or huge, bytes spliced into the YAML text) either pass
validation and fly (exit 0 or 1, a complete .rrd) or are refused (exit 2, one line on stderr, no file).
Flights are capped at a few hundred steps so the examples stay fast; validation sees the mutated values.
The suite runs a fixed (derandomized) set of examples; QSMC_FUZZ_EXAMPLES=2000 runs that many random ones.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import math
import os
import tempfile
from pathlib import Path
from unittest import mock

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from qsmc import cli, sim

ROOT = Path(__file__).resolve().parent.parent
BASE_TEXT = (ROOT / "tests" / "bad_scenarios" / "base.yaml").read_text(encoding="utf-8")
BASE = yaml.safe_load(BASE_TEXT)
EXAMPLES = int(os.environ.get("QSMC_FUZZ_EXAMPLES", "60"))


def _paths(node: object, prefix: tuple = ()) -> list[tuple]:
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for k, v in items:
        out.append(prefix + (k,))
        out.extend(_paths(v, prefix + (k,)))
    return out


def _get(node: object, path: tuple) -> object:
    for p in path:
        node = node[p]
    return node


PATHS = _paths(BASE)
NUMBER_PATHS = [p for p in PATHS if isinstance(_get(BASE, p), (int, float)) and not isinstance(_get(BASE, p), bool)]
KEY_PATHS = [p for p in PATHS if isinstance(p[-1], str)]
ODD_VALUES = ["abc", "", "1e3", "nan", "~", True, False, None, [], {}, [1, 2], [1.0, 2.0, 3.0], {"a": 1},
              {"sine": {"amplitude": 1.0, "omega": 1.0}}, 0, -1, 3, 7.5, math.nan, math.inf, -math.inf,
              1e300, -1e300, 10**30, 1e-300, -0.0, "spiral", "waypoints", "rk4", "implicit", "crashed"]
SPLICES = [":", ": ", "[", "]", "{", "}", ",", "\t", "  ", "- ", "\n", "\n  x: 1\n", "&a ", "*a", "<<: ", "? ",
           "!!python/name:os.system ", "!!float ", "!!int ", "!!map ", "'", '"', "#", "%", "@", "\x00", "\x85",
           "\ufeff", "é", "1e400", ".nan", "---\n"]

mutation = st.one_of(
    st.tuples(st.just("drop"), st.sampled_from(PATHS)),
    st.tuples(st.just("set"), st.sampled_from(PATHS), st.sampled_from(ODD_VALUES)),
    st.tuples(st.just("scale"), st.sampled_from(NUMBER_PATHS),
              st.sampled_from([-1.0, 0.0, 1e-300, 1e-9, 0.5, 2.0, 1e3, 1e9, 1e300])),
    st.tuples(st.just("rename"), st.sampled_from(KEY_PATHS), st.sampled_from(["x", "_", "s"])),
    st.tuples(st.just("float"), st.sampled_from(NUMBER_PATHS), st.floats(allow_nan=True, allow_infinity=True)),
)


def _apply(cfg: dict, m: tuple) -> None:
    kind, path = m[0], m[1]
    try:
        parent = _get(cfg, path[:-1])
        parent[path[-1]]
    except (KeyError, IndexError, TypeError):
        return  # an earlier mutation removed or replaced this part
    key = path[-1]
    if kind == "drop":
        del parent[key]
    elif kind == "set":
        parent[key] = copy.deepcopy(m[2])
    elif kind == "scale":
        v = parent[key]
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            parent[key] = v * m[2] if v else m[2]
    elif kind == "rename" and isinstance(parent, dict):
        parent[key + m[2]] = parent.pop(key)
    elif kind == "float":
        parent[key] = m[2]


def _short_setup(real):
    """sim.setup on at most 300 steps (and 0.3 s): long or fine-stepped mutants still fly briefly."""

    def setup(sc, controller=None):
        cfg = sc.cfg
        short = dataclasses.replace(sc, cfg=cfg.replace(duration=min(cfg.duration, 0.3, 300 * cfg.sim.timestep)))
        return real(short, controller)

    return setup


@settings(max_examples=EXAMPLES, deadline=None, derandomize="QSMC_FUZZ_EXAMPLES" not in os.environ, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(mutations=st.lists(mutation, min_size=1, max_size=3),
       splice=st.none() | st.tuples(st.integers(0, len(BASE_TEXT)), st.sampled_from(SPLICES) |
                                    st.text(st.characters(blacklist_categories=("Cs",)), min_size=1, max_size=4)))
def test_mutated_scenarios_fly_or_fail_in_one_line(mutations: list, splice: tuple | None) -> None:
    cfg = copy.deepcopy(BASE)
    for m in mutations:
        _apply(cfg, m)
    text = yaml.safe_dump(cfg, sort_keys=False, allow_unicode=True)
    if splice is not None:
        pos, s = splice
        pos = min(pos, len(text))
        text = text[:pos] + s + text[pos:]
    with tempfile.TemporaryDirectory() as d:
        src, out = Path(d) / "mutant.yaml", Path(d) / "out" / "x.rrd"
        src.write_text(text, encoding="utf-8")
        out.parent.mkdir()
        stdout, stderr = io.StringIO(), io.StringIO()
        with mock.patch.object(sim, "setup", _short_setup(sim.setup)), \
                contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            try:
                code = cli.main(["run", str(src), "--out", str(out), "-q"])  # any exception here is a traceback
            except SystemExit as e:  # argparse only; never for a scenario
                raise AssertionError(f"SystemExit {e.code}: {stderr.getvalue()}") from None
        o, e = stdout.getvalue(), stderr.getvalue()
        leftovers = sorted(p.name for p in out.parent.iterdir())
    assert code in (0, 1, 2, cli.EXIT_NO_ASSERTIONS), (code, o, e)  # 5: a mutant without (applicable) assertions
    if code == 2:
        assert e.startswith("qsmc: ") and e.endswith("\n") and len(e.splitlines()) == 1, e
        assert o == "" and leftovers == [], (o, leftovers)
    else:
        assert "crashed" in o and leftovers == ["x.rrd"], (o, e, leftovers)
        for line in e.splitlines():
            assert line.startswith(("assertion failed: ", "qsmc: MuJoCo warning: ", "qsmc: no assertion applied")), e


def _dotted(path: tuple) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


SET_PATHS = [_dotted(p) for p in PATHS] + ["nosuch", "vehicle.nosuch", "faults.rotor_speed[9].rotor",
                                            "faults.rotor_speed[2].rotor", "duration.x", "trajectory.waypoints[0].t"]
SET_VALUES = [yaml.safe_dump(v, default_flow_style=True).strip().removesuffix("\n...").removesuffix("...").strip()
              for v in ODD_VALUES] + ["[1", "{a: 1, a: 2}", "*x", "&x 1", "!!python/name:os.system", ""]


@settings(max_examples=max(20, EXAMPLES // 2), deadline=None, derandomize="QSMC_FUZZ_EXAMPLES" not in os.environ,
          database=None, suppress_health_check=[HealthCheck.too_slow])
@given(items=st.lists(st.tuples(st.sampled_from(SET_PATHS) | st.text(min_size=0, max_size=12),
                                st.sampled_from(SET_VALUES) | st.text(max_size=8)), min_size=1, max_size=3))
def test_random_set_overrides_fly_or_fail_in_one_line(items: list) -> None:
    args = []
    for path, value in items:
        args += ["--set", f"{path}={value}"]
    with tempfile.TemporaryDirectory() as d:
        src, out = ROOT / "tests" / "bad_scenarios" / "base.yaml", Path(d) / "x.rrd"
        stdout, stderr = io.StringIO(), io.StringIO()
        with mock.patch.object(sim, "setup", _short_setup(sim.setup)), \
                contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
            code = cli.main(["run", str(src), *args, "--out", str(out), "-q"])
        o, e = stdout.getvalue(), stderr.getvalue()
        leftovers = sorted(p.name for p in Path(d).iterdir())
    assert code in (0, 1, 2, cli.EXIT_NO_ASSERTIONS), (code, o, e)
    if code == 2:
        assert e.startswith("qsmc: ") and len(e.splitlines()) == 1 and o == "" and leftovers == [], (e, o, leftovers)
    else:
        assert "crashed" in o and leftovers == ["x.rrd"], (o, e, leftovers)
