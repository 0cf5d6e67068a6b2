"""Benchmark (issue #22, point 6): what the loops flying a Python controller cost per physics step, in one run.

Flies `--duration` s of a scenario (default hexagon_fault, 1 kHz physics and control) with the built-in proposed
controller, `--repeat` rounds, each round running every variant once (a shared machine's drift then hits them
alike), and prints the median per physics step of:

  (a)  raw mj_step        the scenario's plant at hover, as the Python bindings step it (their timer hook on, as
                          in the Python loop); (a0) the same with the hook off, as the compiled loop steps;
                          (a2) the floor of any per-step Python loop (read qpos/qvel, write ctrl and
                          xfrc_applied, mj_step: benchmarks/run.py's), no controller, no log
  (b)  compiled loop      sim.simulate(loop="compiled"): the whole flight in qsmc/_kernel.c
  (c)  Python loop        sim.simulate(loop="python"): the same flight, bit for bit, in sim._python_loop
  (d)  update             the controller's own `update`, timed by a wrapper in a separate Python-loop flight
                          (its timer's own cost taken off); beside it `applied`, which the loop calls after it
  (e)  loop's own cost    (c) - (d): what the Python loop costs without the controller's update
  (f)  compiled plant     sim.simulate(loop="plant"): the same flight, bit for bit, with the controller flown as a
                          Python controller on the compiled plant (qsmc/plantloop.py), as a plug-in flies
  (g)  its update         the controller's `update`, timed by the wrapper in a separate loop="plant" flight
  (h)  plant's own cost   (f) - (g): what the compiled plant with a Python controller costs without its update

and the ratios (e) / (b) and (h) / (b) against the issue's target of <= 2 (the loop's own cost at most twice the
compiled loop's per-step cost). Every per-step time is the flight's `sim.simulate` wall time (not the set-up) divided by
its physics steps; (d) is per physics step too (summed over the control steps, divided by the physics steps).

    python benchmarks/python_loop.py [--repeat 5] [--duration 10] [--scenario scenarios/hexagon_fault.yaml]
                                     [--set sim.control_rate_hz=250 ...]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

import mujoco  # noqa: E402,F401  (imported before qsmc, as in run.py)
from run import python_loop_floor, raw_floor  # noqa: E402  (benchmarks/run.py: (a), (a0) and (a2), the same floors)

from qsmc import scenario, sim  # noqa: E402

TARGET = 2.0  # issue #22: the Python loop's own cost <= 2 x the compiled loop's per-step cost


def timer_cost(n: int = 200_000) -> float:
    """s that one `t0 = perf_counter(); ...; perf_counter() - t0` interval adds around what it times."""
    pc = time.perf_counter
    total = 0.0
    for _ in range(n):
        t0 = pc()
        total += pc() - t0
    return total / n


def timed_methods(ctrl, names: tuple[str, ...], spent: dict[str, list]) -> None:
    """Wrap `ctrl`'s methods `names` (instance attributes, which the loop's `ctrl.update(...)` finds first) so
    that each adds its wall time and call count to spent[name]."""
    pc = time.perf_counter
    for name in names:
        inner, acc = getattr(ctrl, name), spent.setdefault(name, [0.0, 0])

        def wrapper(*args, _inner=inner, _acc=acc):
            t0 = pc()
            result = _inner(*args)
            _acc[0] += pc() - t0
            _acc[1] += 1
            return result

        setattr(ctrl, name, wrapper)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--duration", type=float, default=10.0, help="s of flight")
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "hexagon_fault.yaml"))
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                    help="a scenario override, e.g. sim.control_rate_hz=250")
    args = ap.parse_args()
    sc = scenario.load(args.scenario, [f"duration={args.duration:g}", "controller.kind=proposed", *args.overrides])
    floor, model, _, hover, n_floor = raw_floor(sc)
    floor0, *_ = raw_floor(sc, timer=False)

    def python_floor() -> None:
        """(a2), benchmarks/run.py's: what any per-step Python loop pays, state in, ctrl out, mj_step."""
        python_loop_floor(model, hover, n_floor)

    n_steps = int(round(sc.cfg.duration / sc.cfg.sim.timestep))
    every = sim.setup(sc).control_every
    why = sim.python_loop_reason(sc)
    if why is not None:
        print(f"{args.scenario}: the compiled loop cannot fly it: {why}", file=sys.stderr)
        return 1
    overhead = timer_cost()

    def flight(loop: str, timed: tuple[str, ...] = ()) -> tuple[float, dict]:
        s = sim.setup(sc)
        spent: dict[str, list] = {}
        timed_methods(s.controller, timed, spent)
        t0 = time.perf_counter()
        log = sim.simulate(s, loop=loop)
        wall = time.perf_counter() - t0
        assert log.loop == loop and log.crash_time is None and log.n == n_steps, (log.loop, log.crash_time, log.n)
        return wall, {k: v[0] - v[1] * overhead for k, v in spent.items()}

    rounds: dict[str, list[float]] = {k: [] for k in ("a", "a0", "a2", "b", "c", "d", "applied", "e", "ratio",
                                                      "f", "g", "h", "ratio_h")}
    for _ in range(args.repeat):
        a, a0, a2 = timing(floor) / n_floor, timing(floor0) / n_floor, timing(python_floor) / n_floor
        b = flight("compiled")[0] / n_steps
        c = flight("python")[0] / n_steps
        _, parts = flight("python", ("update", "applied"))
        d, applied = parts["update"] / n_steps, parts["applied"] / n_steps
        f = flight("plant")[0] / n_steps
        g = flight("plant", ("update",))[1]["update"] / n_steps
        for k, v in (("a", a), ("a0", a0), ("a2", a2), ("b", b), ("c", c), ("d", d), ("applied", applied), ("e", c - d),
                     ("ratio", (c - d) / b), ("f", f), ("g", g), ("h", f - g), ("ratio_h", (f - g) / b)):
            rounds[k].append(v)
    med = {k: statistics.median(v) for k, v in rounds.items()}
    us = lambda v: f"{v * 1e6:8.2f} us"  # noqa: E731
    sets = "".join(f" --set {o}" for o in args.overrides)
    print(f"{Path(args.scenario).name}{sets}, {sc.cfg.duration:g} s: {n_steps} physics steps, the controller every "
          f"{every} ({1.0 / (sc.cfg.sim.timestep * every):g} Hz), proposed controller; medians of {args.repeat} "
          f"rounds, per physics step (timer cost {overhead * 1e9:.0f} ns per timed call, taken off (d))")
    print(f"  (a)  raw mj_step, the bindings' timer hook on      {us(med['a'])}")
    print(f"  (a0) raw mj_step, the hook off                     {us(med['a0'])}")
    print(f"  (a2) any per-step Python loop's floor: state in,   {us(med['a2'])}   a2/b = {med['a2'] / med['b']:.2f}")
    print("       ctrl and xfrc_applied out, mj_step")
    print(f"  (b)  compiled loop                                 {us(med['b'])}   b/a0 = {med['b'] / med['a0']:.2f}")
    print(f"  (c)  Python loop                                   {us(med['c'])}   c/b = {med['c'] / med['b']:.2f}")
    print(f"  (d)  the controller's update (timed separately)    {us(med['d'])}   "
          f"(applied: {med['applied'] * 1e6:.2f} us, counted in (e))")
    print(f"  (e)  Python loop's own cost, (c) - (d)             {us(med['e'])}   e - a = {us(med['e'] - med['a'])}"
          " beside mj_step")
    print(f"  (f)  compiled plant, Python controller              {us(med['f'])}   f/b = {med['f'] / med['b']:.2f}")
    print(f"  (g)  its update (timed separately)                 {us(med['g'])}")
    print(f"  (h)  compiled plant's own cost, (f) - (g)          {us(med['h'])}")
    for key, what in (("ratio", "Python loop own cost, (e)/(b)"), ("ratio_h", "compiled plant own cost, (h)/(b)")):
        ratio = med[key]
        print(f"{what} / compiled loop per-step cost = {ratio:.2f} (median of the per-round ratios; target <= "
              f"{TARGET:g}: {'met' if ratio <= TARGET else 'NOT met'})")
    return 0


def timing(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    raise SystemExit(main())
