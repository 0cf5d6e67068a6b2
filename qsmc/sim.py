"""The closed loop: MuJoCo plant, controller, trajectory, faults, disturbances and noise in one loop.

`run` flies a scenario, checks its assertions and streams its .rrd. The rest lives in one module per concern
and is re-exported here, so that `qsmc.sim.<name>` keeps working: the set-up (`flightsetup`: `Setup`, `setup`),
the Python loop (`pyloop`: `flight_steps`), the flight and its log (`flying`: `simulate`, `loop_lines`,
`python_loop_reason`), the .rrd (`rrdstream`: `write_rrd`); the compiled loop is `kernel`.
"""

from __future__ import annotations

import dataclasses
import importlib
import threading
from dataclasses import dataclass
from typing import Callable

import numpy as np

from . import controllers
from .flightlog import FlightLog
from .flightsetup import (EFFECTS, MAX_TILT_CRASH, TAKEOFF_HEIGHT, InitialState, Setup, _build,  # noqa: F401
                          euler_to_quat, setup, vehicle_params)
from .flying import (LOG_MEMORY, LOOPS, MEMORY_CHUNK, MEMORY_TAPER, _Columns, _decoder, _fields,  # noqa: F401
                     _log_of, _pick, _to_log, _wrench_act, log_fits_in_memory, loop_lines, loop_of, loop_text,
                     LOOP_WORDS, progress_printer,
                     python_loop_reason, simulate)
from .plant import VehicleParams
from .pyloop import (_UNSTABLE, Crash, _block, _crash_reason, _mujoco_warnings, _per_rotor,  # noqa: F401
                     _python_loop, _rotate, _short, flight_steps, quat_to_euler)
from .rrdstream import _log_every, _rrd_params, _RrdStream, flat_params, write_rrd  # noqa: F401
from .scenario import Scenario

@dataclass
class RunResult:
    scenario: Scenario
    log: FlightLog
    assertions: list  # list[metrics.AssertionResult]
    rrd_path: str | None
    wall_time: float  # s, simulation only (with the .rrd streamed meanwhile)
    plant: VehicleParams

    skipped: list = dataclasses.field(default_factory=list)  # the scenario's assertions for other controllers
    # where the metrics come from (`metrics.summarize(log, settings, result.metrics)`): running.RunningMetrics for a
    # log not kept, else metrics.Windows over the log (its error arrays computed once for the assertions and table)
    metrics: object = None
    rrd_error: BaseException | None = None  # why the .rrd could not be written (run(defer_rrd_error=True))
    _summary: object = dataclasses.field(default=None, repr=False)

    @property
    def summary(self):
        """The table `qsmc run` prints (`metrics.summarize`); a run that writes an .rrd computes it meanwhile."""
        if self._summary is None:
            from . import metrics

            self._summary = metrics.summarize(self.log, metrics.Settings.of(self.scenario.cfg), self.metrics)
        return self._summary

    @property
    def applied(self) -> int:
        """How many of the scenario's assertions applied to this flight (were checked)."""
        return len(self.assertions)

    @property
    def status(self) -> str:
        """"passed", "failed", or "unchecked" when no assertion applied (nothing was checked)."""
        if not self.assertions:
            return "unchecked"
        return "passed" if all(a.passed for a in self.assertions) else "failed"

    @property
    def passed(self) -> bool:
        """True only if at least one assertion applied and every one held: zero checks is not a pass."""
        return self.status == "passed"


def run(scenario: Scenario, rrd_path: str | None, controller: controllers.Controller | None = None,
        progress: Callable[[float], None] | None = None, loop: str = "auto", *, keep: str = "auto",
        defer_rrd_error: bool = False) -> RunResult:
    """Fly, check the scenario's assertions, and write the .rrd when `rrd_path` is given.

    The .rrd is streamed while the flight flies (`rerun_log.RrdWriter`, fed from the loop's chunks) and written
    atomically (`qsmc.output`): nothing is left under the name on failure. Raises `output.OutputError` before
    flying if no file can be created at `rrd_path` (e.g. its directory does not exist), and after the flight if
    the .rrd cannot be written, or with `defer_rrd_error` keeps it in `result.rrd_error` (the metrics are still
    good). ``keep``: "auto" keeps the log in memory when it fits (`log_fits_in_memory`; the metrics are the
    batch ones, bit for bit, from `metrics.Windows` in `result.metrics`), else "none": no rows are kept, the metrics
    are accumulated while flying (`running.RunningMetrics`, in `result.metrics`) and `result.log` holds the flight's
    end but no rows.
    """
    import time

    from . import metrics, output, running

    if rrd_path is not None:
        output.check_target(rrd_path)
        # Rerun takes a second or more to import: load it beside the set-up and the flight (the compiled loop
        # runs without the GIL), not before or after them
        threading.Thread(target=importlib.import_module, args=("qsmc.rerun_log",), daemon=True).start()
    s = setup(scenario, controller)
    cfg = scenario.cfg
    settings = metrics.Settings.of(cfg)
    asserted = [a for a in cfg.assertions if metrics.applies(a, s.controller.name)]  # the rest: other kinds' (skipped)
    n_steps = int(round(s.duration / s.model.opt.timestep))
    if keep == "auto":
        keep = "memory" if log_fits_in_memory(n_steps, len(s.telemetry_names)) else "none"
    onset = s.fault_onset
    acc = running.RunningMetrics(running.windows_of(settings, asserted), onset, settings) \
        if keep != "memory" else None
    stream = _RrdStream(scenario, s, rrd_path, n_steps, keep) if rrd_path is not None else None
    sinks = [f for f in (acc.add if acc else None, stream.add if stream else None) if f is not None]

    def on_chunk(c: FlightLog) -> None:
        for f in sinks:
            f(c)

    t0 = time.perf_counter()
    try:
        log = simulate(s, progress, loop, keep=keep, on_chunk=on_chunk if sinks else None,
                       chunk=stream.chunk if stream else None, chunk_views=True,
                       taper=stream.taper if stream else None)
    except BaseException:
        if stream is not None:
            stream.abort()
        raise
    wall = time.perf_counter() - t0
    if acc is not None:
        acc.finish(log.crash_time)
    windows = acc if acc is not None else metrics.Windows(log, settings)  # the assertions and the summary share it
    result = RunResult(scenario, log, [], None, wall, s.plant,
                       [a for a in cfg.assertions if not metrics.applies(a, log.controller)], windows)

    def judge(summary: bool) -> None:
        result.assertions = metrics.check_assertions(log, asserted, settings, windows)
        if summary:
            result.summary  # noqa: B018 (computed now, beside the .rrd's end)

    early = keep == "memory" and log.n < n_steps  # ended early: the .rrd is decimated by the rows it has
    judging = None
    if stream is None or early:
        judge(summary=False)
    else:  # the assertions and the summary are computed in a thread of their own while the file's end is written
        judging = _Background(lambda: judge(summary=True))  # here (Rerun's flush, the fsyncs and the rename wait
        # without the GIL); an interrupt still stops the file here
    if stream is not None:
        failed = None
        try:
            if early:
                stream.abort()
                write_rrd(result, rrd_path)
            else:
                with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's huge values go in as ±inf
                    whole = keep == "memory"  # else the rows are gone: no loss or recovery is marked
                    stream.close(log, metrics.lost_time(log, settings) if whole else None,
                                 metrics.recovered_time(log, settings) if whole else None)
                result.rrd_path = rrd_path
        except Exception as e:  # noqa: BLE001 (an output failure: the flight and its metrics are good)
            failed = e
        finally:
            if judging is not None:
                judging.join()
        if failed is not None:
            if not defer_rrd_error:
                raise failed
            result.rrd_error = failed
    return result


class _Background(threading.Thread):
    """fn() in a thread of its own; `join` waits for it and re-raises what it raised."""

    def __init__(self, fn: Callable[[], object]) -> None:
        super().__init__(name="qsmc-background", daemon=True)
        self.fn, self.error = fn, None
        self.start()

    def run(self) -> None:
        try:
            self.fn()
        except BaseException as e:  # noqa: BLE001 (re-raised by join, in the flight's thread)
            self.error = e

    def join(self, timeout: float | None = None) -> None:
        super().join(timeout)
        if self.error is not None:
            raise self.error

