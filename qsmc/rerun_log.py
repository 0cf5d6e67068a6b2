"""Write flights to one Rerun .rrd file with a ready-made blueprint: the recording stream and its file.

`RrdWriter` opens the recording (its id, name, the scenario's YAML and parameters), streams each flight's rows into
it chunk by chunk as they are flown (`rerun_flight`: the entities, through Rerun's typed column API; `decimate`: how
much of a long flight goes in, planned from its length, so the file stays bounded however long the flight) and at
`close` adds the viewer's layout (`rerun_layout`: plots, markers, blueprint). The file is written atomically by
`qsmc.output` and checked to be one complete .rrd stream (`check_rrd_file`) before it gets its name. `write_rrd`
writes flights that are already flown.

The names other modules import from here stay here: `write_rrd`, `RrdWriter`, `check_rrd_file`, `check_rrd_bytes`,
`RESERVED_NAMES`, `TIMELINE`, the budgets `MAX_SERIES_ROWS`, `MAX_TRANSFORM_ROWS`, `MAX_PATH_POINTS`, and the layout's
`tab_bar_width`, `fit_tab_names`, `crash_text`.
"""

from __future__ import annotations

import contextlib
import os
import re
import struct
import uuid

import numpy as np
import rerun as rr

from qsmc import output, rerun_layout
from qsmc.decimate import MAX_PATH_POINTS, MAX_SERIES_ROWS, MAX_TRANSFORM_ROWS  # noqa: F401 (re-exported)
from qsmc.flightlog import FlightLog
from qsmc.rerun_flight import FLIGHT_COLOURS, REF_COLOUR, TIMELINE, FlightStream, crash_text  # noqa: F401
from qsmc.rerun_flight import log_flight as _log_flight  # RrdWriter.add calls it by this module's name (tests patch it)
from qsmc.rerun_layout import TAB_BAR_PX, fit_tab_names, tab_bar_width  # noqa: F401 (re-exported)

RESERVED_NAMES = frozenset({"world", "scenario"})
_NAME_RE = re.compile(r"[A-Za-z0-9_.-]+")


def write_rrd(path: str | os.PathLike, flights: dict[str, FlightLog], *, scenario_name: str,
              scenario_text: str, params: dict, application_id: str = "qsmc", open_tab: str | None = None,
              lost: dict[str, float] | None = None, recovered: dict[str, float] | None = None) -> None:
    """Write one .rrd holding every flight (one per controller name) plus a blueprint: `RrdWriter` fed each
    flight whole, so a flight streamed chunk by chunk while it flies gives the same samples. `open_tab`: the plot
    tab the viewer opens on (default: the first, "position"); `lost`: when each flight lost control
    (metrics.lost_time, as the caller's tables have it), marked where it is before the crash or without one;
    `recovered`: when each came back to stay (fault onset + metrics.recovery_time), marked after such a loss."""
    logs = {name: log.trimmed() for name, log in flights.items()}
    with RrdWriter(path, {name: log.n for name, log in logs.items()}, scenario_name=scenario_name,
                   scenario_text=scenario_text, params=params, application_id=application_id,
                   open_tab=open_tab) as w:
        for name, log in logs.items():
            w.add(name, log)
        w.close(logs, lost, recovered)


class RrdWriter:
    """One .rrd written while its flights are flown: `add` each flight's rows, chunk by chunk, then `close`.

    Each series is min/max-decimated per bucket of `bucket(name)` consecutive rows, fixed up front from the
    rows the flight is planned to have (`rows`, as `decimate.minmax_indices` would choose for that many), so the file
    stays bounded however long the flight, and a flight fed whole or in chunks gives the same samples (chunks
    of a multiple of the bucket are cheapest). The static parts (line styles, geometry, the paths, the phase
    lane, the fault-onset, lost-control and crash markers, the blueprint) need the whole flight and go out at
    `close`. The file is
    written under a temporary name and renamed at `close`; `abort`, or leaving the `with` block on an
    exception, removes it: nothing is left under the final name.
    """

    def __init__(self, path: str | os.PathLike, rows: dict[str, int], *, scenario_name: str, scenario_text: str,
                 params: dict, application_id: str = "qsmc", open_tab: str | None = None) -> None:
        if not rows:
            raise ValueError("write_rrd needs at least one flight")
        bad = [k for k in rows if not _NAME_RE.fullmatch(k) or k in RESERVED_NAMES]
        if bad:
            raise ValueError(f"invalid flight names {bad}: use [A-Za-z0-9_.-], not {sorted(RESERVED_NAMES)}")
        self.path = os.fspath(path)
        self.open_tab = open_tab
        recording_id = uuid.uuid5(uuid.NAMESPACE_URL, f"qsmc:{application_id}:{scenario_name}")
        self.rec = rec = rr.RecordingStream(application_id, recording_id=recording_id)
        self._flights = {name: FlightStream(rec, name, FLIGHT_COLOURS[i % len(FLIGHT_COLOURS)], len(rows), n, i)
                         for i, (name, n) in enumerate(rows.items())}
        self._done = False
        # Rerun's file sink writes into a pipe, and `output` writes what comes out of it to the file: that sink
        # only logs a failed write or finish (a full disk) and carries on, so the failure could not be seen.
        # `output` names the file only once it is complete (footer checked) and on disk.
        self._files = contextlib.ExitStack()
        f = self._files.enter_context(output.atomic(self.path, verify=check_rrd_file))
        sink = self._files.enter_context(output.pipe_into(f))
        with self._guard():
            rec.save(sink)
            rec.send_recording_name(scenario_name)
            _log_scenario(rec, scenario_text, params)
            rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    @contextlib.contextmanager
    def _guard(self):
        """Rerun's errors raised (strict); on any exception the temporary file is removed."""
        try:
            with rr.error_utils.catch_and_log_exceptions("qsmc.write_rrd", strict=True):
                yield
        except BaseException:
            self.abort()
            raise

    def bucket(self, name: str) -> int:
        """Rows per min/max bucket of flight `name`: chunks of a multiple of it are sent without a copy."""
        return self._flights[name].bucket

    def add(self, name: str, chunk: FlightLog, wait: bool = False) -> None:
        """The next consecutive rows of flight `name` (a FlightLog of `chunk.n` valid rows). `wait`: until Rerun has
        written them (back-pressure: Rerun queues what its file sink has not written yet without bound, so a long
        flight waits here to keep its memory flat; the loop keeps flying meanwhile)."""
        with self._guard():
            _log_flight(self._flights[name], chunk.trimmed())
            if wait:
                self.rec.flush()

    def close(self, flights: dict[str, FlightLog], lost: dict[str, float] | None = None,
              recovered: dict[str, float] | None = None) -> None:
        """Finish and publish the file. `flights` gives each flight's end (crash, fault onset, rotor geometry);
        their rows are not read. `lost`: when each flight lost control (metrics.lost_time; absent or inf: never);
        `recovered`: when it came back to stay (`rerun_flight.recovered_at`)."""
        lost, recovered = lost or {}, recovered or {}
        with self._guard():
            streams = self._flights
            valid = [s for s in streams.values() if s.n]
            t_range = (min((s.t_first for s in valid), default=0.0), max((s.t_last for s in valid), default=1.0))
            plotted = {name: s.plotted(flights[name]) for name, s in streams.items()}
            ended = {name: (s.t_first, s.t_last) for name, s in streams.items() if s.n}
            tabs = rerun_layout.plot_tabs(plotted)
            rerun_layout.log_markers(self.rec, tabs, {n: flights[n] for n in ended}, ended, t_range, lost)
            self.rec.send_blueprint(rerun_layout.blueprint(plotted, t_range, valid[0].end if valid else np.zeros(3),
                                                           tabs, self.open_tab, lost, recovered))
            first = next(iter(streams.values()))
            self.rec.log("world/path_ref", rr.LineStrips3D([first.path_ref.points()], radii=0.004, colors=REF_COLOUR,
                                                           labels="reference", show_labels=False), static=True)
            for name, s in streams.items():
                s.close(flights[name], lost.get(name), recovered.get(name))
        self._done = True
        try:
            self.rec.disconnect()  # Rerun finishes the stream (its footer) and closes its end of the pipe
        except BaseException:
            self._done = False
            self.abort()
            raise
        self._files.close()  # the pipe drained, the file fsynced, verified and renamed; or OutputError

    def abort(self) -> None:
        """Stop writing and remove the temporary file (nothing is left under the final name)."""
        if self._done:
            return
        self._done = True
        with contextlib.suppress(Exception):
            self.rec.disconnect()
        with contextlib.suppress(Exception):  # the temporary file is removed; the writing error is not raised
            self._files.__exit__(_Aborted, _Aborted(), None)

    def __enter__(self) -> RrdWriter:
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is not None:
            self.abort()


_MAGIC, _FOOTER_MAGIC, _FOOTER_TAIL = b"RRF2", b"RRF2FOOT", 32


def check_rrd_bytes(head: bytes, tail: bytes | None = None, size: int | None = None) -> None:
    """Raise ValueError unless this is one complete .rrd stream of Rerun 0.41's format: the stream header, and
    the footer at the very end (u64 offset, u64 length of the footer payload, u32 checksum, "RRF2FOOT", u32
    version) whose payload ends where the footer tail begins. Without `tail` and `size`, `head` is the whole."""
    tail = head[-_FOOTER_TAIL:] if tail is None else tail
    size = len(head) if size is None else size
    if size < len(_MAGIC) + _FOOTER_TAIL or not head.startswith(_MAGIC):
        raise ValueError(f"not a Rerun .rrd stream ({size} bytes)")
    if len(tail) != _FOOTER_TAIL or tail[16 + 4:16 + 4 + 8] != _FOOTER_MAGIC:
        raise ValueError("no .rrd footer at the end")
    offset, length = struct.unpack_from("<QQ", tail)
    if offset + length + _FOOTER_TAIL != size:
        raise ValueError(f"the .rrd footer does not match the size ({offset} + {length} + {_FOOTER_TAIL} != {size})")


def check_rrd_file(path: str | os.PathLike, size: int | None = None) -> None:
    """`check_rrd_bytes` on a file, read back from disk; and its size is `size` if given."""
    with open(path, "rb") as f:
        actual = os.fstat(f.fileno()).st_size
        if size is not None and actual != size:
            raise ValueError(f"{actual} bytes on disk, {size} expected")
        head = f.read(len(_MAGIC))
        f.seek(max(0, actual - _FOOTER_TAIL))
        check_rrd_bytes(head, f.read(_FOOTER_TAIL), actual)




class _Aborted(Exception):
    """Given to the output contexts when a stream is aborted: they remove the temporary file."""



def _log_scenario(rec: rr.RecordingStream, scenario_text: str, params: dict) -> None:
    """Scenario YAML and the parameter table as static markdown documents."""
    fence = "````" if "```" in scenario_text else "```"
    rec.log("scenario/yaml", rr.TextDocument(f"{fence}yaml\n{scenario_text.rstrip()}\n{fence}\n",
                                             media_type=rr.MediaType.MARKDOWN), static=True)
    rec.log("scenario/params", rr.TextDocument(_params_markdown(params), media_type=rr.MediaType.MARKDOWN),
            static=True)


def _params_markdown(params: dict) -> str:
    """Markdown table of (possibly nested) parameters, nested keys joined with dots."""
    rows: list[tuple[str, str]] = []

    def walk(prefix: str, value: object) -> None:
        if isinstance(value, dict) and value:
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        else:
            rows.append((prefix, repr(value) if isinstance(value, str) else str(value)))

    walk("", params)
    cell = lambda s: s.replace("|", "\\|").replace("\n", " ")  # noqa: E731
    return "| parameter | value |\n|---|---|\n" + "".join(f"| `{cell(k)}` | {cell(v)} |\n" for k, v in rows)

