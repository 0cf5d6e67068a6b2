"""The bodies of ``qsmc run``, ``compare``, ``export``, ``report`` and ``tune``: each checks its input (bad input is
`BadInput`, one line, exit 2, before anything flies), flies, prints and writes; `cli` parses the command line
and calls one of them (``qsmc sweep``'s body is `campaign.cmd_sweep`, the report's and tune's files are written
by `report.cmd_report` and `tune.main_tune`). Each returns its exit status (`exitcodes.Exit`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import output, resources
from .exitcodes import BadInput, Exit, output_dir

EXIT_OK, EXIT_FAILED, EXIT_NO_ASSERTIONS = Exit.OK, Exit.FAILED, Exit.NO_ASSERTIONS

def cmd_run(args: argparse.Namespace) -> int:
    sc = _scenario(args.scenario, args.overrides, args.controller)
    from_cli = any(o.split("=", 1)[0].strip() in ("output", "output.rrd") for o in args.overrides)
    out = None if args.no_rrd else _output_path(args.out, sc.cfg.output.rrd, sc.name, from_cli)
    from . import sim  # MuJoCo and NumPy load only once the input is known to be good

    progress = None
    if not args.quiet and sys.stderr.isatty():
        progress = sim.progress_printer(sc.cfg.duration)
    try:
        result = sim.run(sc, None if out is None else str(out), progress=progress, defer_rrd_error=True)
    finally:
        if progress is not None:
            sys.stderr.write("\r" + " " * 60 + "\r")
    _print_summary(result)
    if result.log.crash_time is not None:
        print(f"crashed at t = {result.log.crash_time:.3f} s: {result.log.crash_reason}")
    failed = [a for a in result.assertions if not a.passed]
    for a in failed:
        v = "" if a.text.startswith("crashed") else f": measured {a.measured}"
        print(f"assertion failed: {a.text}{v}", file=sys.stderr)
    if out is not None:
        sys.stdout.flush()  # the metrics are out before the .rrd's failure is told (an OutputError ends the run)
        if result.rrd_error is not None:  # streamed while flying; nothing is left under the name
            raise result.rrd_error
        args.written = out  # for the message if Ctrl-C comes now: the .rrd is complete
        print(f"wrote {out}")
    if result.status == "unchecked":
        print(f"qsmc: no assertion applied: nothing was checked (exit {EXIT_NO_ASSERTIONS})", file=sys.stderr)
        return EXIT_NO_ASSERTIONS
    return EXIT_FAILED if failed else EXIT_OK


def _print_summary(result, out=None) -> None:
    from . import metrics, sim

    out = out or sys.stdout

    log = result.log
    s = result.summary
    w = max(len(r[0]) for r in s.rows)
    print(f"\n{result.scenario.name}: {log.controller}, {log.t_end if log.rows_flown else 0.0:.2f} s flown "
          f"in {result.wall_time:.2f} s wall, "
          f"{sim.loop_text(log.loop, log.loop_note)}", file=out)
    print(f"  {'':<{w}}" + "".join(f"  {c.name:>12}" for c in s.windows), file=out)
    print(f"  {'':<{w}}" + "".join(f"  {c.range:>12}" for c in s.windows), file=out)
    for label, *cells in s.rows:
        print(f"  {label:<{w}}" + "".join(f"  {c:>12}" for c in cells), file=out)
    if s.incomplete:
        print(f"  † {metrics.crash_note(log)}: over the part flown", file=out)
    crash = f"yes, at t = {s.crash_time:.3f} s ({s.crash_reason})" if s.crashed else "no"
    print(f"  {'crashed':<{w}}  {crash}", file=out)
    print(f"  {'peak rotor cmd [rad/s]':<{w}}  {s.peak_omega_cmd:12.1f}", file=out)
    if s.recovery.status != "no fault":
        print(f"  {'recovery':<{w}}  {s.recovery}", file=out)
    if result.assertions:
        print("assertions:", file=out)
        for a in result.assertions:
            val = "" if a.text.startswith("crashed") else f"  (measured {a.measured})"
            print(f"  {'PASS' if a.passed else 'FAIL'}  {a.text}{val}", file=out)
    else:
        others = sorted({a["controller"] for a in result.skipped})
        why = f" (the scenario's {len(result.skipped)} are for {', '.join(others)})" if others else ""
        print(f"no assertion applied to this flight of {log.controller}{why}: nothing was checked", file=out)


def _output_path(arg: str | None, cfg_rrd: str | None, name: str, rrd_from_cli: bool = False) -> Path:
    """Resolve and check the .rrd path before any simulation work.

    --out must name a file in an existing directory; the scenario's output.rrd and the default
    runs/<name>.rrd get their directory created. A scenario file's output.rrd must stay in the output area
    (`scenario_output_problem`) unless it came from the command line (`rrd_from_cli`: a --set of it).
    The file is written by `qsmc.output` (atomically).
    """
    path = Path(arg) if arg is not None else Path(cfg_rrd) if cfg_rrd else Path("runs") / f"{name}.rrd"
    where = f"--out {arg}" if arg is not None else f"output.rrd {path}" if cfg_rrd else str(path)
    if arg is None and cfg_rrd and not rrd_from_cli:
        why = scenario_output_problem(path)
        if why:
            raise BadInput(f"{where}: {why}; a scenario file writes only .rrd files below the current directory "
                           "(give --out on the command line to write elsewhere)")
    _ready(path, where, str(path / f"{name}.rrd"), create=arg is None and not path.is_dir())
    return path


def scenario_output_problem(path: Path) -> str | None:
    """Why a scenario file may not name `path` as its output.rrd, or None: a scenario received from someone
    else must not replace files outside the output area, the current directory's tree (an absolute path, a
    `..`, a folder that is a link leading out of it), nor a file that is not a recording."""
    if path.is_absolute():
        return "an absolute path"
    if ".." in path.parts:
        return "a path with '..' in it"
    if path.suffix.lower() != ".rrd":
        return "not an .rrd file name"
    here = Path.cwd().resolve()
    parent = path.parent.resolve()  # the folders on the way as they are (links followed)
    if parent != here and here not in parent.parents:
        return f"its folder leads to {parent}, outside the current directory"
    return None


def cmd_compare(args: argparse.Namespace) -> int:
    from . import scenario as scn

    sc = scn.load(resources.scenario_path(args.scenario), args.overrides)
    kinds = None if args.controllers is None else _controller_list(args.controllers)
    _check_flyable(sc, kinds or list(sc.cfg.compare.controllers),
                   f"--controllers {args.controllers}" if kinds else f"{sc.path}: compare.controllers")
    if args.jobs is not None and args.jobs < 1:
        raise BadInput(f"--jobs {args.jobs}: must be at least 1")
    if args.seeds is not None and args.seeds < 1:
        raise BadInput(f"--seeds {args.seeds}: must be at least 1")
    if not (args.perturb >= 0.0 and args.perturb < 1.0):
        raise BadInput(f"--perturb {args.perturb:g}: must be at least 0 m and below 1 m")
    if args.perturb and args.seeds is None:
        raise BadInput(f"--perturb {args.perturb:g}: only with --seeds")
    out = _compare_dir(args.out, sc.name)
    if args.seeds is not None:
        return _compare_seeds(args, sc, kinds, out)

    from . import compare, sim

    names = kinds or list(sc.cfg.compare.controllers)
    print(f"{sc.name}: flying {', '.join(names)} ({args.jobs or compare.default_jobs()} processes)", file=sys.stderr)
    result = compare.run(sc, kinds, args.jobs)
    print(f"\n{sc.name}: qsmc compare, {sc.cfg.duration:g} s, seed {sc.cfg.seed}")
    print(compare.table_text(result))
    for line in sim.loop_lines(((f.kind, f.log.loop) for f in result.flights.values()),
                               lambda k: result.flights[k].log.loop_note):
        print(line)
    for f in result.flights.values():
        if f.crashed:
            print(f"{f.kind}: crashed at t = {f.log.crash_time:.3f} s: {f.log.crash_reason}")
    if result.results or result.skipped:
        print("assertions:")
        for who, a in result.results:
            val = "" if who == "compare" or a.text.startswith("crashed") else f"  (measured {a.measured})"
            print(f"  {'PASS' if a.passed else 'FAIL'}  {who + ': ' if who != 'compare' else ''}{a.text}{val}")
        for s in result.skipped:
            print(f"  SKIP  {s}")
    if not result.results:
        print("no assertion applied: nothing was checked")
    failed = [(w, a) for w, a in result.results if not a.passed]
    for who, a in failed:
        print(f"assertion failed: {who + ': ' if who != 'compare' else ''}{a.text}", file=sys.stderr)
    sys.stdout.flush()  # every result is out before the files are written (an OutputError ends the run)
    written = compare.write_tables(result, out)
    if not args.no_rrd:
        written.append(compare.write_rrd(result, out / "compare.rrd"))
    if not args.no_figures:
        written.extend(compare.write_figures(result, out))
    return _compared(written, bool(result.results), bool(failed))


def _compare_seeds(args: argparse.Namespace, sc, kinds: list[str] | None, out: Path) -> int:
    """qsmc compare --seeds N: the claims judged over seeds 1..N (qsmc.seeds)."""
    from . import compare, seeds, sim

    names = kinds or list(sc.cfg.compare.controllers)
    jobs = args.jobs or compare.default_jobs()
    print(f"{sc.name}: flying {', '.join(names)} on seeds 1-{args.seeds} ({len(names) * args.seeds} flights, "
          f"{jobs} processes)", file=sys.stderr)
    result = seeds.run(sc, kinds, args.seeds, jobs, args.perturb)
    print(f"\n{sc.name}: qsmc compare, {sc.cfg.duration:g} s, {seeds._seeds_text(result)}")
    print(seeds.table_text(result))
    flown = [f for c in result.by_seed.values() for f in c.flights.values()]
    python = {f.kind: f.log.loop_note for f in reversed(flown) if f.log.loop != "compiled"}  # its first note
    for line in sim.loop_lines(((f.kind, f.log.loop) for f in flown), python.get):
        print(line)
    if result.results or result.skipped:
        print(f"assertions over the seeds (paired claims: Wilcoxon signed-rank, one-sided, alpha = "
              f"{seeds.stats.ALPHA:g}; the others must hold on every seed):")
        print("\n".join(seeds.claims_text(result)))
    else:
        print("no assertion applied: nothing was checked")
    failed = [j for j in result.results if not j.passed]
    for j in failed:
        print(f"assertion failed: {j.who + ': ' if j.who != 'compare' else ''}{j.text} ({j.detail})", file=sys.stderr)
    print(f"\n{seeds.shown_note(result)}")
    sys.stdout.flush()
    shown = result.shown
    written = seeds.write_tables(result, out) + compare.write_tables(shown, out)
    if not args.no_rrd:
        name = f"{sc.name}_compare_seed{result.representative}_of_{len(result.seeds)}"  # the viewer says which seed
        written.append(compare.write_rrd(shown, out / "compare.rrd", name))
    if not args.no_figures:
        written.extend(compare.write_figures(shown, out))
    result.close()
    return _compared(written, bool(result.results), bool(failed))


def _compared(written: list[Path], applied: bool, failed: bool) -> int:
    """The end of qsmc compare (with or without --seeds): the files written, then the exit status."""
    for p in written:
        print(f"wrote {p}")
    if not applied:
        print(f"qsmc: no assertion applied to the flights: nothing was checked (exit {EXIT_NO_ASSERTIONS})",
              file=sys.stderr)
        return EXIT_NO_ASSERTIONS
    return EXIT_FAILED if failed else EXIT_OK


def _check_flyable(sc, kinds: list[str], label: str) -> None:
    """Bad input if a controller of `kinds` cannot fly on `sc` (the policy without its path, docs/learning.md)."""
    from .scenario.semantics import controller_problem

    for k in kinds:
        problem = controller_problem(sc.cfg, k)
        if problem is not None:
            key = f"controller.{problem[0]}" if k == sc.cfg.controller.kind else f"compare.gains.{k}.{problem[0]}"
            raise BadInput(f"{label}: {key.rstrip('.')}: {problem[1]}")


def _controller_list(arg: str, flag: str = "--controllers") -> list[str]:
    """A comma-separated list of registered controllers, each once; BadInput otherwise."""
    from .controllers import registry

    known = registry.names()
    kinds = [k.strip() for k in arg.split(",") if k.strip()]
    bad = [k for k in kinds if k not in known]
    if bad or not kinds:
        raise BadInput(f"{flag} {arg}: unknown controller {', '.join(bad) or '(none given)'}; "
                       f"expected a comma-separated list of {', '.join(known)}")
    if len(set(kinds)) != len(kinds):
        raise BadInput(f"{flag} {arg}: a controller is listed twice")
    return kinds


def _compare_dir(arg: str | None, name: str) -> Path:
    """The output directory of qsmc compare, resolved, created and checked before any simulation work."""
    return output_dir(arg, Path("runs") / f"{name}_compare")


def cmd_export(args: argparse.Namespace) -> int:
    from . import export

    src = Path(args.source)
    if src.suffix.lower() == ".rrd":
        for flag, given in (("--set", args.overrides), ("--controller", args.controller)):
            if given:
                raise BadInput(f"{flag}: only for a scenario; {src} is an .rrd")
        try:  # first: the flight's name (checked here) may go into the default name
            table = export.rrd_table(src, args.flight)
        except (OSError, ValueError) as e:
            raise BadInput(str(e)) from None
        stem = src.with_suffix("").name + (f".{args.flight}" if args.flight else "")
        out, fmt = _export_path(args.out, src.with_name(f"{stem}.plotted"), args.format, "rrd", args.force)
        what = f"{table.schema.metadata[b'qsmc.flight'].decode()} from {src} (plotted series, see --help)"
    else:
        if args.flight is not None:
            raise BadInput(f"--flight: only for an .rrd; {src} is a scenario")
        sc = _scenario(args.source, args.overrides, args.controller)
        out, fmt = _export_path(args.out, Path("runs") / sc.name, args.format, "log", args.force)
        from . import sim

        result = sim.run(sc, None)
        table = export.log_table(result.log, sc.name)
        crash = f", crashed at t = {result.log.crash_time:.3f} s" if result.log.crash_time is not None else ""
        what = f"{result.log.controller} on {sc.name}, full rate{crash}"
    sys.stdout.flush()
    export.write_table(table, out, fmt)  # an OutputError (exit 3) leaves nothing under the name
    args.written = out
    print(f"wrote {out}: {table.num_rows} rows x {table.num_columns} columns, {what}")
    return EXIT_OK


def _export_path(arg: str | None, default: Path, fmt: str | None, kind: str, force: bool) -> tuple[Path, str]:
    """Resolve and check the output of qsmc export before any simulation work: (path, format). `default` is the
    default name without its suffix; `kind` what is written ("log" or "rrd", export.KINDS): an existing file of
    another kind (or not a qsmc export at all) is replaced only with --force."""
    from .export import KIND_NAMES, format_of, kind_of_file

    path = Path(arg) if arg is not None else default.with_name(f"{default.name}.{fmt or 'parquet'}")
    where = f"--out {arg}" if arg is not None else str(path)
    try:
        fmt = format_of(path, fmt)
    except ValueError as e:
        raise BadInput(f"{where}: {str(e).split(': ', 1)[1]}") from None
    if not force and path.is_file() and (found := kind_of_file(path)) != kind:
        what = KIND_NAMES[found] if found else "not a qsmc export"
        raise BadInput(f"{where}: exists and is {what}; this would replace it by {KIND_NAMES[kind]}: "
                       f"give another --out, or --force to replace it")
    _ready(path, where, str(path / f"flight.{fmt}"), create=arg is None)
    return path, fmt


def cmd_report(args: argparse.Namespace) -> int:
    from . import report

    args.kinds = list(report.PAPER) if args.controllers is None else _controller_list(args.controllers)
    missing = [k for k in report.PAPER if k not in args.kinds]
    if missing:
        raise BadInput(f"--controllers {args.controllers}: the paper's claims are about {', '.join(report.PAPER)}; "
                       f"add {', '.join(missing)} (others may follow them)")
    if args.seeds < report.MIN_SEEDS:
        raise BadInput(f"--seeds {args.seeds}: at least {report.MIN_SEEDS} (a verdict over fewer seeds is no "
                       "distribution)")
    if args.jobs is not None and args.jobs < 1:
        raise BadInput(f"--jobs {args.jobs}: must be at least 1")
    from . import compare, scenario as scn

    args.jobs = args.jobs or compare.default_jobs()
    for case in report.CASES:  # every override is checked on every scenario before anything flies, and every
        sc = scn.load(report.ROOT / case.scenario, args.overrides)  # controller on it, as compare checks them
        _check_flyable(sc, args.kinds, f"--controllers {args.controllers}" if args.controllers else "report")
    if args.docs is not None:
        try:
            args.docs = str(output_dir(args.docs, Path(args.docs)))
        except BadInput as e:
            raise BadInput(str(e).replace("--out ", "--docs ", 1)) from None
    return report.cmd_report(args)


def cmd_tune(args: argparse.Namespace) -> int:
    from . import tune

    try:
        return tune.main_tune(args)
    except tune.TuneError as e:
        raise BadInput(str(e)) from None


def _ready(path: Path, where: str, example: str, create: bool) -> None:
    """An output file's folder made (when `create`: the default path) and the target checked (output.check_target):
    BadInput naming `where` otherwise."""
    if create:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise BadInput(f"{where}: cannot create the output directory {path.parent}: {e.strerror}") from None
    try:
        output.check_target(path, where, example=example)
    except output.OutputError as e:
        raise BadInput(str(e)) from None


def _scenario(source: str, overrides: list[str], controller: str | None):
    """The scenario of qsmc run / export (a file, or a shipped one by name), flown by `controller` when given:
    BadInput (one line) when that controller is unknown or cannot fly it."""
    from . import scenario as scn

    sc = scn.load(resources.scenario_path(source), overrides)
    if controller is not None:
        try:
            _check_flyable(sc, [controller], f"--controller {controller}")
            sc = scn.for_controller(sc, controller)
        except KeyError as e:
            raise BadInput(f"--controller {controller}: {e.args[0]}") from None
    return sc
