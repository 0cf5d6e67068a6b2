"""``qsmc sweep``: check a sweep file, fly what its journal does not hold yet, and write what the rows say.

Output directory (default ``runs/<sweep name>/``):

- ``rows.jsonl``    the journal: one line per finished flight, kept across runs (resuming reads it)
- ``rows.parquet``, ``rows.csv``   one row per flight of the sweep, in sweep order
- ``summary.md``, ``summary.csv``  per controller and axis value (results.py)
- ``envelope_*.png``               envelope figures (with matplotlib)
- ``worst_<controller>.rrd``       the k worst flights of each controller, flown again from their rows

Everything but the journal is made at the end (the worst flights flown again included) and then written as
one set, each file atomically, with SIGINT/SIGTERM held until the set is complete: an interrupted run writes
none of them and leaves the journal whole. A journal line that fails its checksum or is not a row is flown
again (journal.py); an output folder removed or replaced while the sweep runs stops it (exit 3). Exit 0: every assertion holds; 1: an assertion failed or a
flight raised; 2: bad input (nothing flown); 3: an output file could not be written; 130: interrupted.
"""

from __future__ import annotations

import math
import re
import sys
import time
from pathlib import Path

from . import output, resources
from . import sweep as sweep_mod
from .journal import Journal, JournalBusy
from .journal import read as read_journal


def _probe_rate(flights: list, seconds: float = 2.0) -> dict[str, float]:
    """Wall seconds per simulated second of each controller: one short flight of each, in this process."""
    import dataclasses

    from . import engines

    rate: dict[str, float] = {}
    for f in flights:
        if f.controller in rate:
            continue
        sc = f.spec.scenario
        cfg = sc.cfg.replace(duration=min(seconds, sc.cfg.duration))
        row = engines.fly(engines.FlightSpec(dataclasses.replace(sc, cfg=cfg), ""))
        rate[f.controller] = row["wall_time"] / cfg.duration
    return rate


def _estimate(flights: list, rows: dict, processes: int) -> tuple[float, str]:
    done = [f for f in flights if f.spec.key in rows and rows[f.spec.key].get("wall_time")]
    if done:
        sim_s = sum(f.spec.scenario.cfg.duration for f in done)
        per = {None: sum(rows[f.spec.key]["wall_time"] for f in done) / sim_s}
        how = f"from the wall time of {len(done)} finished flights"
    else:
        per = _probe_rate(flights)
        how = "from a 2 s probe flight of each controller in this process"
    todo = [f for f in flights if f.spec.key not in rows]
    cpu = sum(f.spec.scenario.cfg.duration * per.get(f.controller, per.get(None, 0.0)) for f in todo)
    return cpu / processes, how


def _fmt_time(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


class _Progress:
    def __init__(self, total: int, stream=None) -> None:
        self.total, self.stream = total, stream or sys.stderr
        self.tty = self.stream.isatty()
        self.done = self.errors = 0
        self.t0 = time.monotonic()
        self.next_pct = 10

    def update(self, row: dict) -> None:
        self.done += 1
        self.errors += bool(row["error"])
        el = time.monotonic() - self.t0
        eta = el / self.done * (self.total - self.done)
        text = (f"  flown {self.done}/{self.total}  {self.done / el if el else 0:.1f} flights/s  "
                f"eta {_fmt_time(eta)}" + (f"  errors {self.errors}" if self.errors else ""))
        if self.tty:
            self.stream.write("\r" + text.ljust(70))
            self.stream.flush()
        elif 100 * self.done >= self.next_pct * self.total:
            print(text.strip(), file=self.stream, flush=True)
            while 100 * self.done >= self.next_pct * self.total:
                self.next_pct += 10

    def end(self) -> None:
        if self.tty and self.done:
            self.stream.write("\r" + " " * 72 + "\r")
            self.stream.flush()


def cmd_sweep(args) -> int:
    from .exitcodes import BadInput, Exit, output_dir

    EXIT_INTERRUPTED, EXIT_OK = Exit.INTERRUPTED, Exit.OK

    if args.jobs is not None and args.jobs < 1:
        raise BadInput(f"--jobs {args.jobs}: must be at least 1")
    if args.address is not None and args.engine != "ray":
        raise BadInput("--address is for --engine ray")
    sw = sweep_mod.load(resources.sweep_path(args.sweep), args.overrides)  # a file, or a shipped sweep by name
    flights = sw.flights()
    sw.resolve(flights)  # every flight's scenario checked before anything flies
    out = Path(args.out) if args.out else Path("runs") / sw.name
    journal_path = out / "rows.jsonl"
    keys = list(dict.fromkeys(f.spec.key for f in flights))
    if args.dry_run:
        from . import engines

        rows = read_journal(journal_path, engines.row_problem)
        if args.retry_errors:
            rows = {k: r for k, r in rows.items() if not r["error"]}
        from . import engines

        processes = args.jobs or (engines.default_jobs() if args.engine == "local" else 1)
        secs, how = _estimate(flights, rows, processes)
        todo = sum(1 for k in keys if k not in rows)
        dup = len(flights) - len(keys)
        print(f"{sw.name}: {len(flights)} flights ({len(sw.controllers)} controllers × {len(sw.seeds)} seeds × "
              f"{len(flights) // max(1, len(sw.controllers) * len(sw.seeds))} axis points)"
              + (f", {dup} of them the same flight as another" if dup else ""))
        print(f"  {len(keys) - todo} already in {journal_path}, {todo} to fly")
        print(f"  estimate: {_fmt_time(secs)} on {processes} {'CPU' if args.engine == 'ray' else 'process'}"
              f"{'es' if processes != 1 and args.engine != 'ray' else 's' if processes != 1 else ''} "
              f"({how}; crashed flights end early, a loaded machine is slower)")
        return EXIT_OK
    made = [p for p in (out, journal_path) if not p.exists()]  # what a bad --engine/--address must not leave
    out = output_dir(str(out), Path("runs") / sw.name)
    from . import engines

    journal = Journal(journal_path, engines.row_problem)
    try:
        journal.open()
    except JournalBusy as e:
        raise BadInput(str(e)) from None
    except OSError as e:
        raise BadInput(f"{journal_path}: cannot open the journal: {e.strerror or e}") from None
    try:
        return _fly_and_report(args, sw, flights, keys, journal, out)
    except BadInput:  # the engine could not start (nothing flown): leave no empty journal or folder behind
        import contextlib

        journal.close()
        with contextlib.suppress(OSError):
            if journal_path in made and journal_path.stat().st_size == 0:
                journal_path.unlink()
            if out in made:
                out.rmdir()
        raise
    except KeyboardInterrupt:
        on_disk = read_journal(journal_path, engines.row_problem)  # the interrupt may have come between a row's write and its count
        done = sum(1 for k in keys if k in on_disk)
        print(f"\nqsmc sweep: interrupted; {done} of {len(keys)} flights have rows in {journal_path}; "
              "run the same command again to fly the rest", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        journal.close()


_REPLACED = ("{path}: the output directory {out} was removed or replaced while the sweep ran; the rows flown "
             "since went to the journal that was there; run the same command again to fly them into the new one")


def _fly_and_report(args, sw, flights, keys, journal, out: Path) -> int:
    from . import engines, results
    from .exitcodes import BadInput, Exit  # noqa: F401

    EXIT_FAILED, EXIT_OK = Exit.FAILED, Exit.OK

    rows = journal.rows
    if journal.damaged:
        (n, why), more = journal.damaged[0], len(journal.damaged) - 1
        print(f"qsmc sweep: {journal.path}: line {n} is not a row: {why}"
              + (f" (and {more} more line{'s' if more > 1 else ''})" if more else "")
              + "; such a line's flight counts as not flown and is flown again", file=sys.stderr)
    spec_of = {f.spec.key: f.spec for f in flights}
    todo = [spec_of[k] for k in keys if k not in rows or (args.retry_errors and rows[k]["error"])]
    engine = None
    if todo:
        try:
            engine = engines.make(args.engine, args.jobs, args.address)
        except RuntimeError as e:
            raise BadInput(str(e)) from None
        except Exception as e:  # noqa: BLE001 - e.g. Ray cannot reach the address
            raise BadInput(f"--engine {args.engine}: {type(e).__name__}: {str(e).strip().splitlines()[0]}") from None
    print(f"{sw.name}: {len(flights)} flights, {len(keys) - len(todo)} already flown, {len(todo)} to fly"
          + (f" on {engines.describe(engine)}" if engine else ""), file=sys.stderr)
    progress = _Progress(len(todo))
    t0 = time.perf_counter()
    try:
        for spec, row in (engine.run(todo) if engine else ()):
            try:
                journal.append(spec.key, row)
            except OSError as e:
                raise output.OutputError(f"{journal.path}: cannot write the journal: {e.strerror or e}; the rows "
                                         "before this one are kept") from None
            progress.update(row)
            if journal.replaced():
                raise output.OutputError(_REPLACED.format(out=out, path=journal.path))
    finally:
        progress.end()
        if engine is not None:
            engine.close()
    wall = time.perf_counter() - t0
    if todo:
        rss = max(engine.worker_rss.values(), default=math.nan)
        print(f"flew {len(todo)} flights in {wall:.1f} s ({len(todo) / wall:.2f} flights/s) on "
              f"{len(engine.worker_rss)} worker processes (peak RSS {rss:.0f} MB)", file=sys.stderr)
    if journal.replaced():  # also when nothing was flown: the outputs would go beside another journal
        raise output.OutputError(_REPLACED.format(out=out, path=journal.path))
    table = results.table(sw, flights, rows)
    # Everything is made first (the figures drawn, the worst flights flown again), then written as one set with
    # SIGINT/SIGTERM held until the last file is in place: an interrupt before that writes nothing, one during
    # the writing waits for it (seconds). Each file is atomic as well.
    files: list[tuple[str, bytes]] = [("rows.parquet", results.rows_parquet(sw, table)),
                                      ("rows.csv", results.rows_csv(sw, table))]
    gs = results.groups(sw, table)
    md = results.summary_markdown(sw, gs, len(table), len(flights))
    verdicts = results.check(sw, table)
    if verdicts:
        md += "\n## Assertions\n\n" + "\n".join(f"- {'PASS' if v.passed else 'FAIL'} {v.text}" for v in verdicts) + "\n"
    files += [("summary.md", md.encode()), ("summary.csv", results.summary_csv(sw, gs))]
    if not args.no_figures:
        figs = sw.cfg["figures"] if sw.cfg["figures"] is not None else results.default_figures(sw)
        for spec in figs:
            png = results.draw(sw, table, spec)
            if png is None:
                print("qsmc sweep: matplotlib is not installed (pip install 'qsmc[plots]'); skipping the figures")
                break
            files.append((results.figure_name(spec), png))
    worst_lines, worst = [], []
    if not args.no_rrd and sw.cfg["worst"]["k"] > 0:
        worst_lines, worst = _fly_worst(sw, flights, table)
    written = []
    if worst:
        from . import rerun_log  # only now: importing Rerun starts threads, and then workers cannot be forked
    with output.signals_held():
        for name, data in files:
            output.write_bytes(out / name, data)  # atomic; an OutputError (exit 3) names the file
            written.append(out / name)
        for kind, logs, params, lost, back in worst:
            path = out / f"worst_{kind}.rrd"
            try:
                rerun_log.write_rrd(path, logs, scenario_name=f"{sw.name}_worst_{kind}", scenario_text=sw.text,
                                    params=params, lost=lost, recovered=back)
            except output.OutputError:
                raise
            except OSError as e:
                raise output.OutputError(f"{path}: cannot write the .rrd: {e.strerror or e}") from None
            written.append(path)
    _print_report(sw, gs, verdicts, table, worst_lines)
    python = {}  # a flight of each controller that flew the Python loop: the kernel says why
    for r in table:
        if r["loop"] in ("python", "plant"):
            python.setdefault(r["controller"], flights[r["index"]].spec.scenario)
    from . import sim

    for line in sim.loop_lines(((r["controller"], r["loop"]) for r in table),
                               lambda k: sim.python_loop_reason(python[k])):
        print(line)
    for p in written:
        print(f"wrote {p}")
    errors = [r for r in table if r["error"]]
    failed = [v for v in verdicts if not v.passed]
    for v in failed:
        print(f"assertion failed: {v.text}", file=sys.stderr)
    if errors:
        print(f"qsmc sweep: {len(errors)} flights raised an error (the error column of rows.csv); first: "
              f"flight {errors[0]['index']}: {errors[0]['error']}", file=sys.stderr)
    return EXIT_FAILED if failed or errors else EXIT_OK


def _print_report(sw, gs, verdicts, table, worst_lines) -> None:
    from . import results

    print(f"\n{sw.name}: {len(table)} flights")
    print(f"  {'controller':<10} {'flights':>7} {'success':>8} {'95 % CI':>13} {'crashed':>8} {'lost':>6} {'errors':>6}")
    for g in gs:
        if g.axis == "all":
            lo, hi = results.wilson(g.count("success"), g.n)
            print(f"  {g.controller:<10} {g.n:>7} {g.stat('success_rate'):>8.3f} {lo:>6.3f}–{hi:<6.3f} "
                  f"{g.count('crashed'):>8} {g.count('lost'):>6} {g.errors:>6}")
    for line in worst_lines:
        print(line)
    if verdicts:
        print("assertions:")
        for v in verdicts:
            print(f"  {'PASS' if v.passed else 'FAIL'}  {v.text}")


_LAST_KEY = re.compile(r"\[\d+\]")


def flight_name(kind: str, rank: int, flight, seed: int, varying: set[str] | None = None) -> str:
    """The name of a worst flight in its .rrd: the controller, its rank, the value of each axis (of each in
    `varying`, if given: an axis with one value says nothing) and the seed, in the characters an entity path
    takes (e.g. ``proposed_1_delta-600_onset12_seed2``)."""
    from .results import _label

    def short(v) -> str:
        return "".join(c if c.isalnum() or c in "-." else "_" for c in _label(v)).strip("_")[:24]

    parts = [f"{_LAST_KEY.sub('', path).rsplit('.', 1)[-1]}{short(v)}" for path, v in flight.point.items()
             if varying is None or path in varying]
    return "_".join([kind, str(rank), *parts, f"seed{seed}"])


def _fly_worst(sw, flights, table) -> tuple[list[str], list[tuple[str, dict, dict, dict]]]:
    """Fly the k worst flights of each controller again (deterministic: the same scenario and seed) and check
    that they give their rows again: the report's lines and, per controller, (kind, logs by name, params, the
    time each lost control) for worst_<controller>.rrd."""
    from . import engines, metrics, results, sim

    k, by = sw.cfg["worst"]["k"], sw.cfg["worst"]["by"]
    lines = [f"worst {k} flights per controller (crashes first, then lost control, then largest {by}), flown again:"]
    out = []
    varying = {a.path for a in sw.axes if len({sweep_mod.yaml_text(v) for v in a.values}) > 1}
    for kind in sw.controllers:
        picked = results.worst(table, kind, k, by)
        if not picked:
            continue
        logs, params, lost, back = {}, {}, {}, {}
        for rank, r in enumerate(picked, 1):
            f = flights[r["index"]]
            spec = f.spec
            s = sim.setup(spec.scenario)
            log = sim.simulate(s)
            again = engines.measure(log, spec.scenario.cfg)
            same = all(repr(again[c]) == repr(r[c]) for c in again)
            name = flight_name(kind, rank, f, r["seed"], varying)
            every = max(1, round(1.0 / (spec.scenario.cfg.output.log_rate_hz * s.model.opt.timestep)))
            logs[name] = log.decimated(every)
            lost[name] = r["lost_time"]  # the row's (metrics.lost_time at the full rate): the viewer marks it
            back[name] = metrics.recovered_time(log, metrics.Settings.of(spec.scenario.cfg))  # and a recovery after it
            params[f"{name}.flight"] = f"{r['index']}: {sweep_mod.describe(f.point)}, seed {r['seed']}"
            params[f"{name}.state"] = results.worst_text(r)
            params[f"{name}.overrides"] = " ".join(f"--set {o}" for o in f.overrides)
            lines.append(f"  {kind} #{rank}: flight {r['index']} ({sweep_mod.describe(f.point)}, "
                         f"seed {r['seed']}): {results.worst_text(r)}, {by} = {r[by]:.4g}"
                         + ("" if same else "  [NOT the same row when flown again]"))
            if not same:
                print(f"qsmc sweep: flight {r['index']} gave a different row when flown again (was the qsmc "
                      "build changed since it was flown? run with a fresh --out)", file=sys.stderr)
        out.append((kind, logs, params, lost, back))
    return lines, out
