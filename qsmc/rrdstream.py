"""A flight's .rrd: streamed while it flies (`_RrdStream`, fed the loop's chunks), or written after it
(`write_rrd`), atomically either way (`qsmc.output`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .flightlog import FlightLog
from .flightsetup import Setup
from .flying import _pick
from .plant import VehicleParams
from .scenario import Scenario

if TYPE_CHECKING:
    from .sim import RunResult

def flat_params(cfg: dict, prefix: str = "") -> dict[str, object]:
    """The resolved scenario as dotted keys, for the parameter table in the .rrd."""
    out: dict[str, object] = {}
    for k, v in cfg.items():
        key = f"{prefix}{k}"
        if hasattr(v, "items") and k not in ("delta",):  # a section (qsmc.config) or a dict
            out.update(flat_params(v, key + "."))
        elif k not in ("assertions",):
            out[key] = v
    return out


def _rrd_params(sc: Scenario, plant: VehicleParams, controller: str) -> dict:
    params = flat_params(sc.cfg)
    params.update({"plant.mass": plant.mass, "plant.inertia": plant.inertia,
                   "plant.hover_omega": round(plant.hover_omega, 2), "controller.name": controller})
    return params


def _log_every(sc: Scenario) -> int:
    """Steps per row sent to the .rrd (output.log_rate_hz)."""
    return max(1, round(1.0 / (sc.cfg.output.log_rate_hz * sc.cfg.sim.timestep)))



class _RrdStream:
    """The .rrd of one flight, fed its chunks while it flies: every `every`-th row (output.log_rate_hz) and the
    last, as `write_rrd` sends `log.decimated(every)`. A failure stops the stream (its temporary file removed) and
    is raised by `close`; the flight goes on."""

    # steps per chunk: big ones (each costs about 10 ms of Rerun calls whatever its size), shrinking by halves
    # towards the flight's end down to TAPER steps, so that little is left to write after the flight ends
    TARGET_CHUNK = {"memory": 16_384, "file": 32_768, "none": 32_768}
    TAPER = 2048

    def __init__(self, sc: Scenario, s: Setup, path: str, n_steps: int, keep: str) -> None:
        from . import decimate

        self.name = s.controller.name
        self.every = every = _log_every(sc)
        self.planned = -(-n_steps // every) + (1 if n_steps and (n_steps - 1) % every else 0)
        self._open = (path, sc, _rrd_params(sc, s.plant, self.name))
        self.writer = None  # made by the first chunk, in the consumer thread (Rerun loads while the loop flies)
        unit = every * decimate.bucket(self.planned)  # chunks of whole buckets are sent without a copy
        self.chunk = unit * max(1, round(self.TARGET_CHUNK[keep] / unit))
        self.taper = unit * max(1, round(self.TAPER / unit))
        self.wait = keep != "memory"  # back-pressure for a long flight; a log that fits makes a bounded .rrd anyway
        self.k = 0  # rows seen
        self.last: FlightLog | None = None  # the last row seen, if it was not sent
        self.error: BaseException | None = None

    def _writer(self):
        if self.writer is None:
            from . import rerun_log

            path, sc, params = self._open
            self.writer = rerun_log.RrdWriter(path, {self.name: self.planned}, scenario_name=sc.name,
                                              scenario_text=sc.text, params=params)
        return self.writer

    def add(self, c: FlightLog) -> None:
        if self.error is not None or c.n == 0:
            return
        try:
            first = -self.k % self.every
            sel = c if self.every == 1 else _pick(c, np.arange(first, c.n, self.every))
            self._writer().add(self.name, sel, wait=self.wait)
            self.last = None if (self.k + c.n - 1) % self.every == 0 else _pick(c, np.array([c.n - 1]))  # a copy
            self.k += c.n
        except Exception as e:  # noqa: BLE001 (raised by close, after the flight)
            self.error = e
            self.abort()

    def close(self, log: FlightLog, lost: float | None = None, recovered: float | None = None) -> None:
        if self.error is not None:
            raise self.error
        _release_freed()  # the chunks' buffers, freed in the consumer thread, go back before the file's end is made
        w = self._writer()
        if self.last is not None:
            w.add(self.name, self.last)
        w.close({self.name: log}, {self.name: lost}, {self.name: recovered})  # marked in the viewer

    def abort(self) -> None:
        if self.writer is not None:
            self.writer.abort()


def _release_freed() -> None:
    """Give the memory freed so far back to the OS (glibc's malloc_trim; nothing elsewhere). The consumer thread's
    malloc arena keeps what a flight's chunks freed (about 20 MB of an 80 s flight), and the file's end (the
    blueprint, the markers, the summary beside it) would come on top of it: a run's peak RSS, 1-3 ms."""
    trim = _MALLOC_TRIM[0] if _MALLOC_TRIM else _malloc_trim()
    if trim is not None:
        trim(0)


def _malloc_trim():
    import ctypes

    try:
        trim = ctypes.CDLL(None).malloc_trim
        trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    except (AttributeError, OSError):  # not glibc
        trim = None
    _MALLOC_TRIM.append(trim)
    return trim


_MALLOC_TRIM: list = []


def write_rrd(result: RunResult, rrd_path: str) -> None:
    """Write the flight of `result` as a Rerun .rrd, atomically (`qsmc.output`): on failure, nothing is left
    under the name and `output.OutputError` is raised."""
    from . import metrics, rerun_log

    sc, log = result.scenario, result.log
    st = metrics.Settings.of(sc.cfg)
    lost = {log.controller: metrics.lost_time(log, st)} if log.n else None
    back = {log.controller: metrics.recovered_time(log, st)} if log.n else None
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's huge values go in as ±inf
        rerun_log.write_rrd(rrd_path, {log.controller: log.decimated(_log_every(sc))}, scenario_name=sc.name,
                            scenario_text=sc.text, params=_rrd_params(sc, result.plant, log.controller), lost=lost,
                            recovered=back)
    result.rrd_path = rrd_path
