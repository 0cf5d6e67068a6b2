"""One flight's entities in a Rerun recording, sent through Rerun's typed column API as the flight's rows come in.

Under /{flight}/: every scalar series (position, attitude, rotors, wrench, disturbance, controller internals, the
plant effects beyond the paper) on the "sim_time" duration timeline (s), min/max-thinned per bucket as
`decimate.Series` plans it; the drone's pose, geometry and path in the 3-D world; the status lanes (phase: nominal /
fault / lost control / crashed; saturation; a fault lane per rotor) and the events. Every column goes through
`rr.send_columns` with the archetypes' own `.columns(...)` (`rr.SeriesLines`, `rr.Transform3D`, `rr.StateChange`,
`rr.TextLog`, `rr.Arrows3D`); the scalar series, most of the calls, as `rr.ComponentColumn`s of
`rr.Scalars.descriptor_scalars()` over their Float64 values (Rerun's declared type of `Scalars:scalars`, which
`rerun rrd verify` checks) and a sim_time `TimeColumnLike`: the same Arrow arrays as `rr.Scalars.columns` and
`rr.TimeColumn` make, a fifth of their Python cost. The viewer's layout over these entities is `rerun_layout`'s; the
file they go into is `rerun_log`'s.
"""

from __future__ import annotations

import colorsys
import functools
import math
from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import rerun as rr

from qsmc import decimate
from qsmc.flightlog import FlightLog
from qsmc.rotor_faults import FAULTS

TIMELINE = "sim_time"

Colour = tuple[int, int, int]
FLIGHT_COLOURS: tuple[Colour, ...] = (
    (76, 155, 232), (242, 142, 43), (89, 194, 106), (225, 87, 89),
    (176, 122, 161), (237, 201, 72), (118, 183, 178), (255, 157, 167),
)
REF_COLOUR: Colour = (190, 190, 190)
FAULT_COLOUR: Colour = (255, 170, 0)
CRASH_COLOUR: Colour = (235, 60, 60)
LOST_COLOUR: Colour = (225, 80, 225)  # lost control without (or before) a crash: neither the fault's nor the crash's
RECOVERED_COLOUR: Colour = (60, 200, 200)  # back in the recovery band after losing control, to stay: not "nominal"
SPIN_COLOURS: dict[int, Colour] = {1: (217, 64, 51), -1: (51, 115, 217)}  # reaction torque +z / -z
_RAD2DEG = np.rad2deg(np.float64(1.0))  # 180 / pi, as numpy's rad2deg multiplies by it

AXES = ("x", "y", "z")
ANGLES = ("roll", "pitch", "yaw")
WRENCH = (("T", "N"), ("Mx", "N m"), ("My", "N m"), ("Mz", "N m"))


def crash_text(log: FlightLog) -> str:
    """'crashed at 40.17 s: tilt over 80 degrees': how the viewer names a flight's end (the plots' legends, the
    world view's title, the 3-D label at the crash, the events)."""
    return f"crashed at {log.crash_time:.2f} s: {log.crash_reason or 'unknown'}"


def lost_at(log: FlightLog, lost: float | None) -> float | None:
    """The time the viewer marks a flight's loss of control: `lost` (metrics.lost_time: the first time ‖e_p‖
    exceeds the scenario's metrics.lost_band after metrics.settle, or the crash), if finite and before the crash;
    None if it never lost control or only by crashing (the crash says it)."""
    if lost is None or not math.isfinite(lost) or (log.crash_time is not None and lost >= log.crash_time):
        return None
    return float(lost)


def recovered_at(log: FlightLog, lost: float | None, recovered: float | None) -> float | None:
    """When a flight that lost control (`lost_at`) came back to stay: `recovered` (the time metrics.recovery's
    band holds from, to the end: fault onset + recovery_time), if finite and after the loss; else None."""
    t = lost_at(log, lost)
    if t is None or log.crash_time is not None or recovered is None or not math.isfinite(recovered) or recovered <= t:
        return None  # (a crashed flight did not recover: metrics.recovery)
    return float(recovered)


def end_label(name: str, log: FlightLog, lost: float | None, recovered: float | None = None) -> str:
    """A flight's name with its end, where it did not fly to the end in control: the drone's 3-D label."""
    if log.crash_time is not None:
        return f"{name} crashed {log.crash_time:.2f} s"
    t = lost_at(log, lost)
    if t is None:
        return name
    r = recovered_at(log, lost, recovered)
    return f"{name} lost control {t:.2f} s" + ("" if r is None else f", recovered {r:.2f} s")


def nanoseconds(seconds: np.ndarray | Sequence[float]) -> np.ndarray:
    """Seconds rounded to whole int64 nanoseconds (Rerun would truncate float seconds)."""
    return np.round(np.asarray(seconds, dtype=np.float64) * 1e9).astype(np.int64)


class _Times:
    """The sim_time index column of int64 nanoseconds, the Arrow array rr.TimeColumn(TIMELINE, duration=ns) makes
    (duration[ns], no nulls), wrapping the numpy buffer: a `TimeColumnLike` of Rerun's send_columns, without
    TimeColumn's per-call conversions (~60 us of the ~250 us a series' send cost; tests/test_rerun_log.py checks the
    arrays equal)."""

    __slots__ = ("array",)

    def __init__(self, ns: np.ndarray) -> None:
        ns = np.ascontiguousarray(ns, dtype=np.int64)
        self.array = pa.Array.from_buffers(pa.duration("ns"), len(ns), [None, pa.py_buffer(ns)])

    def timeline_name(self) -> str:
        return TIMELINE

    def as_arrow_array(self) -> pa.Array:
        return self.array


def time_column(ns: np.ndarray) -> _Times:
    """The sim_time index column of int64 nanoseconds."""
    return _Times(ns)


_SCALARS, _NAMES = rr.Scalars.descriptor_scalars(), rr.SeriesLines.descriptor_names()
_ONE_ROW = np.array([0, 1], dtype=np.int32)


class _Batch:
    """Values of one component as Rerun declares them (Scalars:scalars Float64, SeriesLines:names Utf8), a
    `ComponentBatchLike`."""

    __slots__ = ("descriptor", "array")

    def __init__(self, descriptor: rr.ComponentDescriptor, array: pa.Array) -> None:
        self.descriptor, self.array = descriptor, array

    def component_descriptor(self) -> rr.ComponentDescriptor:
        return self.descriptor

    def as_arrow_array(self) -> pa.Array:
        return self.array


def scalars_column(y: np.ndarray) -> rr.ComponentColumn:
    """rr.Scalars.columns(scalars=y)'s one column (one scalar per row), built from the array directly: the same
    Arrow list array without the archetype's per-call conversions (~130 us a call)."""
    values = pa.array(np.ascontiguousarray(y, dtype=np.float64), type=pa.float64())
    return rr.ComponentColumn(_SCALARS, _Batch(_SCALARS, values), offsets=np.arange(len(y) + 1, dtype=np.int32))


def _names_column(label: str) -> rr.ComponentColumn:
    """rr.SeriesLines.columns(names=[label])'s one column, built directly (the same Arrow array)."""
    return rr.ComponentColumn(_NAMES, _Batch(_NAMES, pa.array([label], type=pa.utf8())), offsets=_ONE_ROW)


def seconds_column(seconds: np.ndarray | Sequence[float]) -> _Times:
    """The sim_time index column of times in seconds, rounded to whole nanoseconds."""
    return time_column(nanoseconds(seconds))


def send_scalars(rec: rr.RecordingStream, path: str, ns: np.ndarray, y: np.ndarray) -> None:
    """Samples of one scalar series (Float64) at the int64 nanoseconds `ns`."""
    if len(y) == 0:
        return
    rec.send_columns(path, indexes=[time_column(ns)], columns=[scalars_column(y)])


def line_style(label: str, colour: Colour, width: float, visible: bool | None,
               policy: str) -> rr.ComponentColumnList:
    """One series' static style, rr.SeriesLines(names=label, colors=colour, widths=width, visible_series=[visible],
    aggregation_policy=policy) as one-row columns (visible=None: without visible_series), for a static
    `send_columns` (sent straight to the file, not through the batcher)."""
    return rr.ComponentColumnList([_names_column(label), *_look(colour, width, visible, policy)])


@functools.lru_cache(maxsize=512)
def _look(colour: Colour, width: float, visible: bool | None, policy: str) -> tuple[rr.ComponentColumn, ...]:
    """The style's columns but the name: a few of them serve every series of a flight (each column costs ~50 us)."""
    kw = {} if visible is None else {"visible_series": [bool(visible)]}
    return tuple(rr.SeriesLines.columns(colors=[colour], widths=[width], aggregation_policy=[policy], **kw))


def marker(rec: rr.RecordingStream, path: str, t: float, lo: float, hi: float, label: str,
           colour: Colour = FAULT_COLOUR, width: float = 1.5) -> None:
    """A vertical line at time t from lo to hi (two samples at the same time)."""
    rec.send_columns(path, indexes=[seconds_column([t, t])], columns=[scalars_column(np.array([lo, hi]))])
    rec.send_columns(path, indexes=[], columns=line_style(label, colour, width, None, "Off"))


def take(log: FlightLog, idx: np.ndarray) -> FlightLog:
    """A copy of the rows idx of a chunk."""
    kw = {k: getattr(log, k) for k in log.__dataclass_fields__}
    for k in log.SERIES + log.OPTIONAL_SERIES:
        if kw[k] is not None:
            kw[k] = np.asarray(kw[k])[:log.n][idx]
    kw["n"] = len(idx)
    return FlightLog(**kw)


SEND_SAMPLES = 4096  # a series' samples go out in batches of at least this many (a send_columns call costs ~0.1 ms)


class _SeriesOut:
    """One scalar series on its way to the file: its thinning, its style, and the thinned samples not sent yet
    (sent once there are `SEND_SAMPLES` of them, and at the end; while `held`, the series is 0 throughout so far and
    nothing is sent)."""

    def __init__(self, thin: decimate.Series, style: rr.ComponentColumnList, held: bool) -> None:
        self.thin, self.style, self.held, self.styled = thin, style, held, False
        self.pending: list[tuple[np.ndarray, np.ndarray]] = []
        self.n = 0  # samples pending

    def add(self, rec: rr.RecordingStream, path: str, ns: np.ndarray, y: np.ndarray) -> None:
        if len(y):
            self.pending.append((ns, y))
            self.n += len(y)
        if not self.held and self.n >= SEND_SAMPLES:
            self.send(rec, path)

    def send(self, rec: rr.RecordingStream, path: str) -> None:
        if self.pending:
            ns, y = zip(*self.pending)
            send_scalars(rec, path, np.concatenate(ns), np.concatenate(y))
        self.pending, self.n = [], 0


class FlightStream:
    """What one flight's rows leave between chunks: series states, and the whole-flight facts `close` needs."""

    def __init__(self, rec: rr.RecordingStream, name: str, colour: Colour, n_flights: int, rows: int,
                 index: int = 0) -> None:
        self.rec, self.name, self.colour, self.n_flights = rec, name, colour, n_flights
        # several flights overlaid (they start at one point): the name at this fraction of the path, not on the drone
        self.label_at = None if n_flights == 1 else (index + 0.5) / n_flights
        self.plot_every = max(1, rows // decimate.PLOT_POINTS)  # the rows the layout's y ranges come from
        self.plot_rows: list[FlightLog] = []
        self.end = np.zeros(3)  # the last position
        self.fault_bits: dict[int, int] = {}  # per rotor: the fault bits of the last row
        self.fault_words: dict[int, set[str]] = {}  # per rotor: every fault state it was in
        self.wind = False  # the flight logs the wind
        self.fdi_detected = False  # the detector's decision was sent (fdi.py: an event at its instant)
        self.bucket, self.stride, path = decimate.plan(rows)  # stride: of the drone's pose
        self.path, self.path_ref = decimate.Thinned(path), decimate.Thinned(path)
        self.series: dict[str, _SeriesOut] = {}
        self.n = 0
        self.t_first = self.t_last = 0.0
        self.start = np.zeros(3)
        self.last_pose: tuple[int, np.ndarray, np.ndarray] | None = None  # (ns, pos, quat) of the last row
        self.saturated: bool | None = None  # of the last row

    def send(self, path: str, ns: np.ndarray, y: np.ndarray, label: str, colour: Colour, width: float, *,
             visible: bool = True, omit_zero: bool = False) -> None:
        """The next rows of one scalar series (its line style goes with the first). With `omit_zero`, a series that
        is 0 throughout the flight is left out: its samples wait until one is not 0 (at most two per bucket)."""
        y = np.asarray(y, dtype=np.float64)
        s = self.series.get(path)
        if s is None:
            s = self.series[path] = _SeriesOut(decimate.Series(self.bucket),
                                               line_style(label, colour, width, visible, "MinMax"), omit_zero)
        if s.held and np.any(y != 0.0):  # not 0 throughout after all: what waited goes out with the next samples
            s.held = False
        if not s.held and not s.styled:
            self.rec.send_columns(path, indexes=[], columns=s.style)
            s.styled = True
        s.add(self.rec, path, *s.thin.push(ns, y))

    def _flush(self) -> None:
        """The last samples of every series (but those held: 0 throughout)."""
        for path, s in self.series.items():
            s.add(self.rec, path, *s.thin.push(np.zeros(0, np.int64), np.zeros(0), final=True))
            if not s.held:
                s.send(self.rec, path)

    def plotted(self, log: FlightLog) -> FlightLog:
        """Every `plot_every`-th row of the flight (with the end facts of `log`): what the layout reads of it, the
        same rows as `decimate.thin_curve` takes of the whole flight."""
        rows = self.plot_rows
        kw = {k: getattr(log, k) for k in log.__dataclass_fields__}
        for k in log.SERIES + log.OPTIONAL_SERIES:
            if rows and getattr(rows[0], k) is not None:
                kw[k] = np.concatenate([getattr(r, k) for r in rows])
            elif kw[k] is not None:
                kw[k] = np.asarray(kw[k])[:0]
        kw["n"] = sum(r.n for r in rows)
        return FlightLog(**kw)

    def close(self, log: FlightLog, lost: float | None = None, recovered: float | None = None) -> None:
        """The flight's end: the last samples, the drone's geometry and path, the status lanes and events (`lost`: when
        it lost control, metrics.lost_time; `recovered`: when it came back to stay, onset + metrics.recovery_time)."""
        rec, name = self.rec, self.name
        if self.n == 0:
            rec.log(f"{name}/events", rr.TextLog(f"{name}: empty flight log", level=rr.TextLogLevel.WARN), static=True)
            return
        self._flush()
        _log_drone_end(self, log, lost, recovered)
        _log_status(self, log, lost, recovered)
        _log_plant_effects_end(self)


def log_flight(fs: FlightStream, log: FlightLog) -> None:
    """The next rows of one flight under /{name}/: every scalar series, the pose, the saturation lane.

    Each scalar series is sent as soon as it is computed, so that Rerun's file writer thread (it compresses every
    chunk) works alongside the rest of this. The log's fields may be strided column views of a row buffer: each is
    read once, into one contiguous row per component."""
    t = np.asarray(log.t, dtype=np.float64)
    if len(t) == 0:
        return
    name, colour, n_flights = fs.name, fs.colour, fs.n_flights
    if fs.n == 0:
        fs.t_first, fs.start = float(t[0]), np.array(log.pos[0], dtype=np.float64)
    ns = nanoseconds(t)  # once for the chunk; every series and index column takes from it
    hue = lambda k, n: component_colour(colour, k, n, 1)  # noqa: E731
    ref = REF_COLOUR if n_flights == 1 else mix(colour, REF_COLOUR, 0.75)  # a reference never looks like a flight
    _log_drone(fs, log, ns)

    def send(path: str, y: np.ndarray, label: str, c: Colour, width: float, *, visible: bool = True,
             omit_zero: bool = False) -> None:
        fs.send(path, ns, y, label, c, width, visible=visible, omit_zero=omit_zero)

    pos, pos_ref = by_component(log.pos), by_component(log.pos_ref)
    pos_err = pos - pos_ref
    for k, ax in enumerate(AXES):
        send(f"{name}/position/{ax}", pos[k], f"{name} {ax} [m]", colour, 1.5)
        send(f"{name}/position_ref/{ax}", pos_ref[k], f"{name} {ax} ref [m]", REF_COLOUR, 1.0)
        send(f"{name}/position_error/{ax}", pos_err[k], f"{name} e_{ax} [m]", hue(k, 3), 1.0, visible=False)
    err_norm = np.linalg.norm(pos_err.T, axis=1)
    send(f"{name}/position_error/norm", err_norm, f"{name} |e_p| [m]", colour, 2.0)

    euler, euler_ref = deg(by_component(log.euler)), deg(by_component(log.euler_ref))
    euler_meas = deg(by_component(log.euler_meas))
    att_err = wrap180(euler - euler_ref)
    for k, ang in enumerate(ANGLES):
        send(f"{name}/attitude/{ang}", euler[k], f"{name} {ang} [deg]", colour, 1.5)
        send(f"{name}/attitude_ref/{ang}", euler_ref[k], f"{name} {ang} ref [deg]", ref, 1.0)
        send(f"{name}/attitude_measured/{ang}", euler_meas[k], f"{name} {ang} meas [deg]",
             mix(colour, (0, 0, 0), 0.35), 1.0)
        send(f"{name}/attitude_error/{ang}", att_err[k], f"{name} e_{ang} [deg]",
             component_colour(colour, k, 3, n_flights), 1.5)

    omega_act, omega_cmd = by_component(log.omega_act), by_component(log.omega_cmd)
    for i in range(log.omega_cmd.shape[1]):
        c = hue(i, log.omega_cmd.shape[1])
        send(f"{name}/rotors/omega_act/{i + 1}", omega_act[i], f"{name} omega{i + 1} [rad/s]", c, 1.5)
        send(f"{name}/rotors/omega_cmd/{i + 1}", omega_cmd[i], f"{name} omega{i + 1} cmd [rad/s]",
             mix(c, (255, 255, 255), 0.5), 1.0)

    wrench_act, wrench_cmd = by_component(log.wrench_act), by_component(log.wrench_cmd)
    for k, (w, unit) in enumerate(WRENCH):
        c = colour if k == 0 else hue(k - 1, 3)
        send(f"{name}/wrench/act/{w}", wrench_act[k], f"{name} {w} [{unit}]", c, 1.5)
        send(f"{name}/wrench/cmd/{w}", wrench_cmd[k], f"{name} {w} cmd [{unit}]", mix(c, (255, 255, 255), 0.5), 1.0)

    dist_force, dist_torque = by_component(log.dist_force), by_component(log.dist_torque)
    drag = by_component(log.drag_force)
    for k, ax in enumerate(AXES):  # what the loop applied besides the rotors; a series 0 throughout is left out
        c, pale_k = hue(k, 3), mix(hue(k, 3), (255, 255, 255), 0.5)
        for path, y, label, c_k, width in ((f"force/{ax}", dist_force[k], f"F_{ax} [N]", c, 1.5),
                                           (f"drag/{ax}", drag[k], f"drag {ax} [N]", pale_k, 1.0),
                                           (f"torque/{ax}", dist_torque[k], f"M_{ax} body [N m]", c, 1.5)):
            send(f"{name}/disturbance/{path}", y, f"{name} {label}", c_k, width, omit_zero=True)

    telemetry = by_component(log.telemetry)
    for k, tel in enumerate(log.telemetry_names):
        send(f"{name}/controller/{rr.escape_entity_path_part(tel)}", telemetry[k], f"{name} {tel}",
             hue(k, len(log.telemetry_names)), 1.2)

    _log_saturation(fs, log, ns)
    _log_plant_effects(fs, log, ns, send)
    fs.path.add(log.pos)
    fs.path_ref.add(log.pos_ref)
    fs.plot_rows.append(take(log, np.arange(-fs.n % fs.plot_every, len(t), fs.plot_every)))
    fs.end = np.array(log.pos[-1], dtype=np.float64)
    fs.n += len(t)
    fs.t_last = float(t[-1])



def deg(rad: np.ndarray) -> np.ndarray:
    """np.rad2deg; for float64 the same product x * (180/pi), in numpy's faster multiply loop (bit-identical, see
    test_deg_andwrap180_are_bitwise_numpy)."""
    return rad * _RAD2DEG if rad.dtype == np.float64 else np.rad2deg(rad)


def wrap180(d: np.ndarray) -> np.ndarray:
    """(d + 180) % 360 - 180, computing the slow floating-point modulo only where d + 180 is outside [0, 360)."""
    d = d + 180.0
    outside = ~((d >= 0.0) & (d < 360.0))  # NaN too
    if outside.any():
        d[outside] %= 360.0
    d -= 180.0
    return d


def _send_pose(rec: rr.RecordingStream, base: str, ns: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> None:
    quat = np.asarray(quat, dtype=np.float64)
    norm = np.linalg.norm(quat, axis=1, keepdims=True)
    quat = np.where(norm > 1e-9, quat / np.where(norm > 1e-9, norm, 1.0), [1.0, 0.0, 0.0, 0.0])
    rec.send_columns(base, indexes=[time_column(ns)],
                     columns=rr.Transform3D.columns(translation=np.asarray(pos).astype(np.float32),
                                                    quaternion=quat[:, [1, 2, 3, 0]].astype(np.float32)))


def _log_drone(fs: FlightStream, log: FlightLog, ns: np.ndarray) -> None:
    """The animated pose: every `fs.stride`-th row of the flight (and its last, at close, as _stride_indices)."""
    first = -fs.n % fs.stride
    idx = np.arange(first, len(ns), fs.stride)
    if len(idx):
        _send_pose(fs.rec, f"{fs.name}/world/drone", ns[idx], log.pos[idx], log.quat[idx])
    last = len(ns) - 1
    fs.last_pose = None if (fs.n + last) % fs.stride == 0 else \
        (ns[last:], log.pos[last:].copy(), log.quat[last:].copy())


def _log_drone_end(fs: FlightStream, log: FlightLog, lost: float | None = None, recovered: float | None = None) -> None:
    """The last pose, the static quadrotor geometry (labelled with the flight's end) and the path flown."""
    rec, name, colour = fs.rec, fs.name, fs.colour
    base = f"{name}/world/drone"
    if fs.last_pose is not None:
        _send_pose(rec, base, *fs.last_pose)
    rotors = np.asarray(log.rotor_positions, dtype=np.float64)
    arm = float(np.max(np.linalg.norm(rotors[:, :2], axis=1))) if len(rotors) else 0.0
    arm = arm if arm > 1e-6 else 0.15
    hub = max(0.2 * arm, 0.02)
    label = end_label(name, log, lost, recovered)
    rec.log(f"{base}/body", rr.Boxes3D(half_sizes=[hub, hub, 0.4 * hub], colors=colour, fill_mode="solid",
                                       labels=label, show_labels=fs.label_at is None), static=True)
    rec.log(f"{base}/arms", rr.LineStrips3D([[[0.0, 0.0, 0.0], p] for p in rotors], radii=0.006,
                                            colors=(160, 160, 160)), static=True)
    spin = [SPIN_COLOURS.get(int(np.sign(s)), (200, 200, 200)) + (170,) for s in log.rotor_spin[:len(rotors)]]
    rec.log(f"{base}/rotors", rr.Cylinders3D(lengths=0.006, radii=log.rotor_radius, centers=rotors + [0.0, 0.0, 0.01],
                                             colors=spin, fill_mode="solid",
                                             labels=[f"rotor {i + 1}" for i in range(len(rotors))], show_labels=False),
            static=True)
    rec.log(f"{base}/heading", rr.Arrows3D(vectors=[[1.3 * arm, 0.0, 0.0]], colors=(255, 230, 80), radii=0.006),
            static=True)
    path = fs.path.points()
    if fs.label_at is not None and len(path):
        rec.log(f"{name}/world/label", rr.Points3D([path[min(int(fs.label_at * len(path)), len(path) - 1)]],
                                                   radii=0.02, colors=colour, labels=label, show_labels=True),
                static=True)
    rec.log(f"{name}/world/path_flown", rr.LineStrips3D([path], radii=0.006, colors=colour,
                                                        labels=f"{name} path", show_labels=False), static=True)


def onset_in_flight(log: FlightLog, t_first: float, t_last: float) -> bool:
    """A fault onset is marked only if the flight reached it (not after a crash, nor at t = 1e300 s)."""
    return log.fault_onset is not None and t_first <= log.fault_onset <= t_last


def _log_saturation(fs: FlightStream, log: FlightLog, ns: np.ndarray) -> None:
    """The allocator saturation lane: a state change wherever `saturated` changes (and at the first row)."""
    sat = np.asarray(log.saturated, dtype=bool)
    head = fs.saturated is None or bool(sat[0]) != fs.saturated
    change = np.flatnonzero(np.concatenate(([head], sat[1:] != sat[:-1])))
    fs.saturated = bool(sat[-1])
    if len(change):
        fs.rec.send_columns(f"{fs.name}/status/saturation", indexes=[time_column(ns[change])],
                            columns=rr.StateChange.columns(state=np.where(sat[change], "saturated", "ok").tolist()))


def _log_status(fs: FlightStream, log: FlightLog, lost: float | None = None, recovered: float | None = None) -> None:
    """Flight phase lane, the fault / lost-control / crash events, and the lanes' configurations."""
    rec, name = fs.rec, fs.name
    times, states = [fs.t_first], ["nominal"]
    if onset_in_flight(log, fs.t_first, fs.t_last):
        times.append(float(log.fault_onset))
        states.append("fault")
        rec.send_columns(f"{name}/events", indexes=[seconds_column([log.fault_onset])],
                         columns=rr.TextLog.columns(text=[f"{name}: fault onset at t={log.fault_onset:.3f} s"],
                                                    level=[rr.TextLogLevel.WARN]))
    t_lost = lost_at(log, lost)
    if t_lost is not None:
        times.append(t_lost)
        states.append("lost")
        rec.send_columns(f"{name}/events", indexes=[seconds_column([t_lost])],
                         columns=rr.TextLog.columns(text=[f"{name}: lost control at t={t_lost:.3f} s"],
                                                    level=[rr.TextLogLevel.ERROR]))
    t_back = recovered_at(log, lost, recovered)
    if t_back is not None:
        times.append(t_back)
        states.append("recovered")
        rec.send_columns(f"{name}/events", indexes=[seconds_column([t_back])],
                         columns=rr.TextLog.columns(text=[f"{name}: recovered at t={t_back:.3f} s (in the recovery "
                                                          f"band from then to the end)"],
                                                    level=[rr.TextLogLevel.INFO]))
    if log.crash_time is not None:
        times.append(float(log.crash_time))
        states.append("crashed")
        rec.send_columns(f"{name}/events", indexes=[seconds_column([log.crash_time])],
                         columns=rr.TextLog.columns(
                             text=[f"{name}: crashed at t={log.crash_time:.3f} s: {log.crash_reason or 'unknown'}"],
                             level=[rr.TextLogLevel.ERROR]))
    order = np.argsort(times, kind="stable")
    rec.send_columns(f"{name}/status/phase", indexes=[seconds_column(np.asarray(times)[order])],
                     columns=rr.StateChange.columns(state=[states[i] for i in order]))
    crashed = f"crashed {log.crash_time:.2f} s" if log.crash_time is not None else "crashed"
    lost_label = f"lost control {t_lost:.2f} s" if t_lost is not None else "lost control"
    back_label = f"recovered {t_back:.2f} s" if t_back is not None else "recovered"
    rec.log(f"{name}/status/phase", rr.StateConfiguration(
        values=["nominal", "fault", "lost", "recovered", "crashed"],
        labels=["nominal", "fault", lost_label, back_label, crashed],
        colors=[(70, 160, 90), FAULT_COLOUR, LOST_COLOUR, RECOVERED_COLOUR, CRASH_COLOUR]), static=True)
    rec.log(f"{name}/status/saturation", rr.StateConfiguration(
        values=["ok", "saturated"], labels=["", "saturated"],
        colors=[(90, 90, 90), (230, 120, 40)]), static=True)


WIND_ARROW_SCALE = 0.1  # m of arrow per m/s of wind


def _log_plant_effects(fs: FlightStream, log: FlightLog, ns: np.ndarray, send) -> None:
    """The next rows of the effects beyond the paper (None when off): a fault lane per rotor, the wind (series and an
    arrow at the drone in the 3-D view), the measurements beside the truth, the rotors' thrust fraction. What needs
    the whole flight (the lanes' states, the arrow's style) goes out at close (`_log_plant_effects_end`)."""
    rec, name = fs.rec, fs.name
    if log.rotor_fault is not None:
        bits = np.asarray(log.rotor_fault, dtype=np.int64)
        for i in range(bits.shape[1]):
            b = bits[:, i]
            prev = fs.fault_bits.get(i)
            change = np.flatnonzero(np.concatenate(([prev is None or b[0] != prev], b[1:] != b[:-1])))
            fs.fault_bits[i] = int(b[-1])
            words = {v: " + ".join(k.label for k in FAULTS.values() if v & k.bit) or "healthy" for v in np.unique(b)}
            fs.fault_words.setdefault(i, set()).update(words.values())
            if len(change):
                rec.send_columns(f"{name}/status/rotor{i + 1}", indexes=[time_column(ns[change])],
                                 columns=rr.StateChange.columns(state=[words[v] for v in b[change]]))
        eff = by_component(log.rotor_effectiveness)
        for i in range(eff.shape[0]):
            send(f"{name}/plant/effectiveness/{i + 1}", eff[i], f"{name} rotor {i + 1} thrust fraction",
                 component_colour((200, 80, 60), i, eff.shape[0], 1), 1.2)
    if log.rotor_fault is not None and "fdi_e1" in log.telemetry_names:  # the detector (fdi.py) against the truth
        j = log.telemetry_names.index("fdi_e1")
        est = by_component(log.telemetry[:, j:j + 4])
        true = by_component(np.where(np.asarray(log.rotor_fault, dtype=np.int64) & 8, 0.0, log.rotor_effectiveness))
        for i in range(est.shape[0]):
            c = component_colour(fs.colour, i, est.shape[0], 1)
            send(f"{name}/fdi/estimate/{i + 1}", est[i], f"{name} rotor {i + 1} estimated", c, 1.5)
            send(f"{name}/fdi/true/{i + 1}", true[i], f"{name} rotor {i + 1} true", mix(c, (255, 255, 255), 0.5), 1.0)
        det = log.telemetry[:, j + 5]
        if not fs.fdi_detected and det.size and det.max() > 0.0:
            k = int(np.argmax(det > 0.0))
            fs.fdi_detected = True
            rotor = int(log.telemetry[k, j + 4])
            fs.rec.send_columns(f"{name}/events", indexes=[seconds_column([float(log.t[k])])],
                                columns=rr.TextLog.columns(
                                    text=[f"{name}: detector: rotor {rotor} faulty at t={log.t[k]:.3f} s "
                                          f"(estimated thrust fraction {log.telemetry[k, j + rotor - 1]:.2f})"],
                                    level=[rr.TextLogLevel.WARN]))
            marker(fs.rec, f"{name}/fdi/decision", float(log.t[k]), 0.0, 1.0, f"{name} detector: rotor {rotor}")
    if log.wind is not None:
        wind = by_component(log.wind)
        for k, ax in enumerate(AXES):
            send(f"{name}/plant/wind/{ax}", wind[k], f"{name} wind {ax} [m/s]",
                 component_colour((60, 140, 220), k, 3, 1), 1.2)
        idx = np.arange(-fs.n % fs.stride, len(ns), fs.stride)  # as the pose (the last row: not repeated at close)
        if len(idx):
            rec.send_columns(f"{name}/world/wind", indexes=[time_column(ns[idx])],
                             columns=rr.Arrows3D.columns(origins=log.pos[idx].astype(np.float32),
                                                         vectors=(WIND_ARROW_SCALE * log.wind[idx]).astype(np.float32)))
        fs.wind = True
    for series, truth, what, unit in (("pos_meas", log.pos, "position", "m"), ("vel_meas", log.vel, "velocity", "m/s"),
                                      ("rates_meas", log.rates, "body_rates", "rad/s")):
        meas = getattr(log, series)
        if meas is None or truth is None:
            continue
        m, tr = by_component(meas), by_component(truth)
        for k, ax in enumerate(AXES if series != "rates_meas" else ("p", "q", "r")):
            send(f"{name}/plant/{what}_measured/{ax}", m[k], f"{name} {ax} meas [{unit}]", (120, 120, 120), 1.0)
            if series != "pos_meas":  # the true position is logged already
                send(f"{name}/plant/{what}/{ax}", tr[k], f"{name} {ax} [{unit}]", (40, 40, 40), 1.2)


def _log_plant_effects_end(fs: FlightStream) -> None:
    """The rotor fault lanes' states and the wind arrow's style, once the whole flight is known."""
    rec, name = fs.rec, fs.name
    for i, words in fs.fault_words.items():
        names = sorted(words, key=lambda w: (w != "healthy", w))
        rec.log(f"{name}/status/rotor{i + 1}", rr.StateConfiguration(
            values=names, labels=[f"rotor {i + 1}: {w}" if w != "healthy" else "" for w in names],
            colors=[(70, 160, 90) if w == "healthy" else FAULT_COLOUR for w in names]), static=True)
    if fs.wind:
        rec.log(f"{name}/world/wind", rr.Arrows3D.from_fields(colors=(60, 140, 220), radii=0.008,
                                                               labels="wind", show_labels=False), static=True)



def by_component(a: np.ndarray) -> np.ndarray:
    """A (n, c) field as a C-contiguous (c, n) array: row k is component k."""
    a = np.asarray(a)
    if a.T.flags.c_contiguous:
        return a.T
    rows = np.empty(a.shape[::-1], dtype=a.dtype)
    rows.T[...] = a  # walks `a` in its own order (one pass over a row buffer), 2-3x faster than ascontiguousarray(a.T)
    return rows





def mix(a: Colour, b: Colour, w: float) -> Colour:
    """(1-w)*a + w*b."""
    return tuple(int(round((1.0 - w) * x + w * y)) for x, y in zip(a, b))  # type: ignore[return-value]


def component_colour(flight: Colour, k: int, n: int, n_flights: int) -> Colour:
    """Distinct hues for the components of a single flight, shades of the flight colour when overlaying flights."""
    if n_flights == 1:
        r, g, b = colorsys.hsv_to_rgb((k / max(n, 1) + 0.02) % 1.0, 0.65, 0.95)
        return int(r * 255), int(g * 255), int(b * 255)
    w = (k / (n - 1) - 0.5) if n > 1 else 0.0
    return mix(flight, (255, 255, 255), 0.8 * w) if w > 0 else mix(flight, (0, 0, 0), -0.8 * w)
