"""`simulate`: one flight of a `Setup` in the compiled loop when it can, else in the Python loop, and its log.

Which loop flies and why (`python_loop_reason`, `loop_lines`), how the loop's rows become a `FlightLog` (filled
block by block while flying: `_Columns`, `_to_log`), and how much of a log is kept (`log_fits_in_memory`).
"""

from __future__ import annotations

import math
import sys
from typing import Callable, Iterable

import mujoco
import numpy as np

from . import controllers
from .flightlog import BOOL_FIELDS, EXTRA_LAYOUT, EXTRA_WIDTH, ROW_LAYOUT, ROW_WIDTH, FlightLog
from .flightsetup import MAX_TILT_CRASH, TAKEOFF_HEIGHT, Setup, setup
from .plant import BODY, ROTOR_SPIN, allocation_matrix, rotor_positions
from .pyloop import _crash_reason, _mujoco_warnings, _python_loop, _short
from .scenario import Scenario, ScenarioError

LOOPS = ("auto", "compiled", "plant", "python")
# FlightLog.loop: which loop flew a flight, as the commands say it (loop_text, loop_lines)
LOOP_WORDS = {"compiled": "compiled loop", "plant": "compiled plant, Python controller", "python": "Python loop"}


LOG_MEMORY = 1 << 30  # bytes: a flight whose log needs more is not kept in memory (QSMC_LOG_MEMORY_MB overrides)


def log_fits_in_memory(n_steps: int, telemetry: int) -> bool:
    """Whether a flight of n_steps steps, with `telemetry` values per row, keeps its whole log in memory
    (keep="auto"): its rows and the FlightLog made of them (`flightlog.bytes_per_step`) must fit in LOG_MEMORY
    (QSMC_LOG_MEMORY_MB) and in half the memory available."""
    import os

    from .flightlog import bytes_per_step
    from .scenario import available_memory

    need = n_steps * bytes_per_step(telemetry)
    limit = int(float(os.environ.get("QSMC_LOG_MEMORY_MB", LOG_MEMORY / 2**20)) * 2**20)
    free = available_memory()
    return need <= limit and (free is None or need <= free // 2)


def simulate(s: Setup, progress: Callable[[float], None] | None = None, loop: str = "auto", *, keep: str = "auto",
             on_chunk: Callable[[FlightLog], None] | None = None, chunk: int | None = None,
             spill_dir: str | None = None, chunk_views: bool = False, taper: int | None = None) -> FlightLog:
    """Fly the scenario; stops early at a crash (floor hit after take-off, tilt > 80°, divergence).

    ``loop``: "auto" flies the compiled loop (`kernel`) when it can and the Python loop otherwise;
    "python" forces the Python loop; "compiled" raises `kernel.Unsupported` where it cannot be used.
    Both loops give bit-identical flights.

    ``keep``: what the returned FlightLog holds (docs/long_flights.md). "memory": every row, in memory;
    "file": every row, in a temporary file (`spill_dir`, default the system's) mapped read-only (np.memmap
    columns: file-backed access to a flight too long for memory); "none": no rows (n = 0; `rows_flown` and
    `t_end` say how far it flew), for a caller that takes the chunks; "auto": memory if the log fits
    (`log_fits_in_memory`), else file.
    ``on_chunk(log)``: each block of `chunk` consecutive rows as they are flown, as a FlightLog of its own
    rows (its arrays are its own, or with `chunk_views` views of the loop's buffer valid only during the call;
    crash_time is not known yet); with `taper`, the compiled loop's last blocks shrink by halves down to `taper`
    rows (`logstore.Rows`), so that little is left to consume when the loop ends. While the compiled loop flies it
    is called from a worker thread (the loop runs without the GIL meanwhile); an exception in it ends the flight.
    """
    from . import kernel, logstore, plantloop

    if loop not in LOOPS:
        raise ValueError(f"loop must be one of {LOOPS}, not {loop!r}")
    model = s.model
    data = mujoco.MjData(model)
    s.initial.apply(data)
    takeoff = -math.inf if s.initial.airborne else TAKEOFF_HEIGHT  # airborne from the first step
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BODY)
    width = ROW_WIDTH + len(s.telemetry_names) + (EXTRA_WIDTH if s.effects else 0)
    n_steps = int(round(s.duration / model.opt.timestep))
    if keep == "auto":
        keep = "memory" if log_fits_in_memory(n_steps, len(s.telemetry_names)) else "file"
    if keep == "file":
        why = logstore.spill_check(n_steps, width, spill_dir)
        if why is not None:
            raise ScenarioError(f"duration: {why}")
    consume = None
    columns = _Columns(n_steps, width, s.controller, s, model) if keep == "memory" else None
    if columns is not None:  # the log's fields are filled while flying; a chunk is their rows
        def consume(rows: np.ndarray, k0: int) -> None:
            with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's values are ±inf, as in the batch
                part = columns.fill(rows, k0)
                if on_chunk is not None:
                    on_chunk(part if chunk_views else _pick(part, np.arange(part.n)))
    elif on_chunk is not None:
        decode = _decoder(s, model, copy=not chunk_views)
        def consume(rows: np.ndarray, k0: int) -> None:
            with np.errstate(over="ignore", invalid="ignore"):  # a diverged flight's values are ±inf, as in the batch
                on_chunk(decode(rows))
    # kept in memory, the fields are the log (`columns`): the loop's rows pass through two chunk buffers
    kept = columns is not None
    out = logstore.Rows(n_steps, width, keep="none" if kept else keep,
                        chunk=chunk or (MEMORY_CHUNK if kept else logstore.CHUNK_ROWS), consume=consume,
                        threaded=True, spill_dir=spill_dir, taper=taper or (MEMORY_TAPER if kept else None))
    with _mujoco_warnings() as mj_messages:
        why = "loop=python" if loop == "python" else kernel.unavailable()
        flown, plant = None, None  # plant: why the controller is Python's on the compiled plant
        cos_crash = math.cos(MAX_TILT_CRASH)
        try:
            if why is None:
                try:  # what the kernel knows, asked before the first step
                    encoded = kernel._encode(s, model, body, takeoff, cos_crash,
                                             python={"auto": None, "compiled": False, "plant": True}[loop])
                except kernel.Unsupported as e:
                    why = str(e)
                else:
                    plant = encoded[3]
                    if plant is None:
                        flown = kernel.simulate(s, data, body, width, takeoff, cos_crash, progress, out, encoded)
                    else:
                        flown = _run(plantloop.plant_steps(s, data, body, width, takeoff, cos_crash, progress, out,
                                                           encoded))
            if flown is None:
                if loop in ("compiled", "plant"):
                    raise kernel.Unsupported(why)
                flown = _python_loop(s, data, body, progress, takeoff, out)
        except BaseException:  # an interrupt, a fatal error, an exception in on_chunk: the consumer stops
            out.abort()
            raise
    rows, crash = flown
    crash_time = crash_reason = None
    if crash is not None:
        crash_time, crash_reason = crash[0], _crash_reason(crash[1], crash[2], mj_messages)
    for msg in dict.fromkeys(_short(m) for m in mj_messages):
        if crash_reason is None or msg not in crash_reason:
            print(f"qsmc: MuJoCo warning: {msg}", file=sys.stderr)
    if rows is None:  # keep="none"
        rows = np.zeros((0, width))
    if columns is not None:
        log = columns.log(out.emitted, crash_time, crash_reason)
    else:
        log = _to_log(rows, s.controller, s, crash_time, crash_reason, model, copy=False)
    log.loop, log.loop_note = ("python", why) if why is not None else ("plant", plant) if plant is not None \
        else ("compiled", "")
    log.rows_flown, log.t_end = out.emitted, out.t_end
    log.crash_kind = None if crash is None else crash[1].name.lower()  # ExitStatus as a word: tilt, floor, ...
    return log


# a log kept in memory is filled in while flying, from two buffers of MEMORY_CHUNK rows (4.6 MB each at 70 columns),
# but for at most MEMORY_TAPER rows after the loop has ended
MEMORY_CHUNK, MEMORY_TAPER = 8192, 2048


def _decoder(s: Setup, model: mujoco.MjModel, copy: bool = True) -> Callable[[np.ndarray], FlightLog]:
    """Rows (k, width) to a FlightLog of its own arrays, or of views of `rows` (a chunk of the flight)."""
    return lambda rows: _to_log(rows, s.controller, s, None, None, model, copy=copy)


def _run(steps) -> tuple:
    """A flight generator (pyloop.flight_steps, plantloop.plant_steps) run to its end: its return value."""
    try:
        while True:
            next(steps)
    except StopIteration as end:
        return end.value


def loop_of(sc: Scenario) -> tuple[str, str]:
    """(FlightLog.loop, FlightLog.loop_note) that `simulate` ("auto") gives a flight of `sc`: "compiled" (note ""),
    "plant" (the compiled plant with a Python controller; the note says why the controller is Python's) or "python"
    (the kernel's reason: `kernel.unavailable`, or the `kernel.Unsupported` its encoder raises before the first step).
    Builds the set-up, flies nothing (tests/test_loops.py checks it against flown notes)."""
    from . import kernel

    why = kernel.unavailable()
    if why is not None:
        return "python", why
    s = setup(sc)
    try:
        note = kernel._encode(s, s.model, 0, 0.0, 1.0, python=None)[3]  # what simulate asks first; no MjData touched
    except kernel.Unsupported as e:
        return "python", str(e)
    return ("compiled", "") if note is None else ("plant", note)


def python_loop_reason(sc: Scenario) -> str | None:
    """Why `simulate` ("auto") does not fly all of `sc` in C (`loop_of`'s note: the Python loop's reason, or why the
    controller is Python's on the compiled plant), or None where it flies the compiled loop."""
    return loop_of(sc)[1] or None


def loop_text(loop: str, note: str) -> str:
    """How `qsmc run` names the loop of a flight: "compiled loop", "compiled plant, Python controller (why)",
    "Python loop (why)"."""
    return LOOP_WORDS[loop] + (f" ({note})" if note and loop != "compiled" else "")


def loop_lines(flown: Iterable[tuple[str, str | None]], why: Callable[[str], str | None]) -> list[str]:
    """What `qsmc compare`, `compare --seeds`, `sweep` and `tune` say about the loops, from (controller, loop) per
    flight (`FlightLog.loop`, a row's ``loop``; None for a flight that raised): one line per controller of which a
    flight flew the Python loop, with `why(controller)` (the kernel's reason), one per controller that flew the
    compiled plant with its Python controller (`why`: why the controller is Python's), then one naming the
    controllers that flew the compiled loop (docs/loop.md, "What the Python loop costs": its measured cost per step)."""
    counts: dict[str, dict[str, int]] = {}
    for kind, loop in flown:
        if loop is not None:
            c = counts.setdefault(kind, {"compiled": 0, "plant": 0, "python": 0})
            c[loop] += 1
    lines = []
    for kind, c in counts.items():
        n = sum(c.values())
        for loop, what in (("python", "Python loop{some}, an order of magnitude slower per step than the compiled loop"),
                           ("plant", "compiled plant{some}, Python controller (the kernel flies the plant and pauses "
                                     "for its update at each control step)")):
            if c[loop]:
                some = "" if c[loop] == n else f" in {c[loop]} of its {n} flights"
                lines.append(f"{kind}: {what.format(some=some)}: {why(kind) or 'see FlightLog.loop_note'} "
                             "(docs/loop.md)")
    compiled = [k for k, c in counts.items() if c["compiled"]]
    if compiled:
        lines.append(f"compiled loop: {', '.join(compiled)}")
    return lines


def _fields(a: np.ndarray, ctrl: controllers.Controller, s: Setup) -> dict[str, np.ndarray]:
    """Views of the rows `a` by FlightLog field: flightlog.ROW_LAYOUT, the telemetry, then flightlog.EXTRA_LAYOUT
    when the flight has plant effects."""
    fields, col = {}, 0
    for name, width in ROW_LAYOUT:
        fields[name] = a[:, col] if width == 1 else a[:, col:col + width]
        col += width
    fields["telemetry"] = a[:, col:col + len(s.telemetry_names)]
    col += len(s.telemetry_names)
    if s.effects:
        for name, width in EXTRA_LAYOUT:
            fields[name] = a[:, col:col + width]
            col += width
    return fields


def _wrench_act(fields: dict[str, np.ndarray], mc: np.ndarray) -> np.ndarray:
    """What the rotors produce: M_c @ (effectiveness * omega_act^2), row by row, one rotor after the other in
    elementwise numpy: no BLAS call, whose threads would spin on the cores the loop and the .rrd writer use, and
    whose sums differ with the number of rows (a chunk's rows would not equal the same rows of the whole flight)."""
    eff = fields["rotor_effectiveness"] if "rotor_effectiveness" in fields else 1.0
    u = eff * fields["omega_act"] ** 2
    w = np.multiply.outer(u[:, 0], mc[:, 0])
    for j in range(1, mc.shape[1]):
        w += np.multiply.outer(u[:, j], mc[:, j])
    return w


def _log_of(fields: dict[str, np.ndarray], n: int, ctrl: controllers.Controller, s: Setup, crash_time: float | None,
            crash_reason: str | None, model: mujoco.MjModel, rotors: np.ndarray | None = None) -> FlightLog:
    return FlightLog(**fields, telemetry_names=s.telemetry_names, n=n, fault_onset=s.fault_onset,
                     crash_time=crash_time, crash_reason=crash_reason, controller=ctrl.name,
                     rotor_positions=rotor_positions(model) if rotors is None else rotors, rotor_spin=ROTOR_SPIN)


def _to_log(a: np.ndarray, ctrl: controllers.Controller, s: Setup, crash_time: float | None,
            crash_reason: str | None, model: mujoco.MjModel, copy: bool = True) -> FlightLog:
    """The FlightLog of rows `a`: each field a copy (metrics are faster on them), or with copy=False (a log spilled
    to a file) a view of its columns."""
    fields = {name: (v.astype(bool) if name in BOOL_FIELDS else v.copy() if copy else v)
              for name, v in _fields(a, ctrl, s).items()}
    fields["wrench_act"] = _wrench_act(fields, allocation_matrix(model))
    return _log_of(fields, len(a), ctrl, s, crash_time, crash_reason, model)


class _Columns:
    """A flight's FlightLog fields as their own arrays, filled block by block as the loop hands its rows over: in
    the consumer thread, while the compiled loop flies, so that no copy of the whole log is left for after the
    flight. Each field and value is what `_to_log` gives of the same rows."""

    def __init__(self, n_steps: int, width: int, ctrl: controllers.Controller, s: Setup,
                 model: mujoco.MjModel) -> None:
        self.ctrl, self.s, self.model = ctrl, s, model
        self.mc, self.rotors = allocation_matrix(model), rotor_positions(model)
        self.arrays = {name: np.empty((n_steps,) + v.shape[1:], dtype=bool if name in BOOL_FIELDS else float)
                       for name, v in _fields(np.empty((0, width)), ctrl, s).items()}
        self.arrays["wrench_act"] = np.empty((n_steps, self.mc.shape[0]))

    def fill(self, rows: np.ndarray, k0: int) -> FlightLog:
        """Rows k0 <= k < k0 + len(rows); returns them as a FlightLog (of views of the fields' arrays)."""
        k = k0 + len(rows)
        for name, v in _fields(rows, self.ctrl, self.s).items():
            self.arrays[name][k0:k] = v
        part = {name: a[k0:k] for name, a in self.arrays.items()}
        part["wrench_act"][...] = _wrench_act(part, self.mc)
        return _log_of(part, len(rows), self.ctrl, self.s, None, None, self.model, self.rotors)

    def log(self, n: int, crash_time: float | None, crash_reason: str | None) -> FlightLog:
        """The first n rows (all that were filled)."""
        return _log_of({name: a[:n] for name, a in self.arrays.items()}, n, self.ctrl, self.s, crash_time,
                       crash_reason, self.model, self.rotors)


def progress_printer(duration: float, stream=sys.stderr) -> Callable[[float], None]:
    def show(t: float) -> None:
        stream.write(f"\r  simulating  t = {t:6.2f} / {duration:.1f} s  [{100.0 * t / duration:3.0f}%]")
        stream.flush()
    return show



def _pick(log: FlightLog, idx: np.ndarray) -> FlightLog:
    """The rows idx of a chunk."""
    kw = {k: getattr(log, k) for k in log.__dataclass_fields__}
    for k in log.SERIES + log.OPTIONAL_SERIES:
        if kw[k] is not None:
            kw[k] = kw[k][:log.n][idx]
    kw["n"] = len(idx)
    return FlightLog(**kw)

