"""Command line: ``qsmc run SCENARIO``, ``qsmc compare SCENARIO``, ``qsmc export SOURCE``, ``qsmc sweep SWEEP``,
``qsmc tune TRAIN``, ``qsmc report``.
Exit status 0 = assertions hold, 1 = one failed, 2 = bad input, 3 = an output file could not be written, 5 = flown
but no assertion applied (nothing was checked; as pytest's 5 for "no tests collected"), 130 = interrupted.

This module parses the command line (`_parser`: every subcommand's arguments and help), installs the signal policy
and turns the errors into exit codes (`main`); the subcommands' bodies are in `commands` (and `campaign`)."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading

from . import commands, output
from .exitcodes import BadInput, Exit

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_OUTPUT, EXIT_INTERRUPTED = (Exit.OK, Exit.FAILED, Exit.BAD_INPUT, Exit.OUTPUT,
                                                                       Exit.INTERRUPTED)
EXIT_NO_ASSERTIONS = Exit.NO_ASSERTIONS  # flown, but no assertion applied: CI must not go green on zero checks


class _Parser(argparse.ArgumentParser):
    """argparse with qsmc's one-line errors: `qsmc: sweep: the following arguments are required: sweep (qsmc
    sweep --help)`, exit 2, instead of a usage block of four or five lines. The subcommands' parsers are of
    this class too (argparse makes them with the parent's class)."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        cmd = self.prog.removeprefix("qsmc").strip()
        self.exit(EXIT_BAD_INPUT, f"qsmc: {cmd + ': ' if cmd else ''}{message} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    from . import version

    from .controllers import registry

    entries = registry.entries()
    kinds = list(entries)
    epilog = "controllers:\n" + "".join(f"  {n:<9} {_wrap(e.doc or e.title)}\n" for n, e in entries.items())
    p = _Parser(prog="qsmc", description="Fault-tolerant quadrotor control test bench on MuJoCo.")
    p.add_argument("--version", action="version", version=f"qsmc {version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    r = sub.add_parser("run", help="fly one scenario and check its assertions",
                       formatter_class=argparse.RawDescriptionHelpFormatter, epilog=epilog,
                       description="Fly one scenario headless, print metrics, check its assertions and write "
                                   "a Rerun .rrd. Exit 0 if every assertion holds, 1 if one fails, 2 on bad input, "
                                   "3 if the .rrd cannot be written, 5 if no assertion applied to the flight.")
    r.add_argument("scenario", help="scenario YAML file, e.g. scenarios/hexagon_fault.yaml, or the name of a shipped "
                   "scenario, e.g. hexagon_fault (python -m qsmc.resources lists them)")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override a scenario value, e.g. --set controller.attitude.K=6 (repeatable)")
    r.add_argument("--out", help="output .rrd path (default: output.rrd of the scenario, else runs/<name>.rrd)")
    r.add_argument("--no-rrd", action="store_true", help="do not write a .rrd")
    r.add_argument("--controller", metavar="KIND",
                   help=f"fly this controller instead of the scenario's: {', '.join(kinds)} (see below); "
                        "its gains come from the scenario's compare.gains, else the registered defaults")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress line")

    c = sub.add_parser(
        "compare", help="fly several controllers on one scenario and compare them",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Fly every listed controller on the same scenario (same seed) in parallel processes, print "
                    "one metrics table, write it as table.md and table.csv, one compare.rrd with every flight "
                    "under its own entity path, and PNG figures (with matplotlib, the 'plots' extra). Exit 0 if "
                    "every assertion holds (the per-flight assertions of each flown controller and the "
                    "scenario's compare.assertions), 1 if one fails, 2 on bad input, 3 if an output file "
                    "cannot be written, 5 if none applied.",
        epilog=epilog + "Gains of the other kinds: compare.gains.<kind> in the scenario, else the registered defaults.")
    c.add_argument("scenario", help="scenario YAML file, e.g. scenarios/hexagon_fault.yaml, or the name of a shipped "
                   "scenario, e.g. hexagon_fault (python -m qsmc.resources lists them)")
    c.add_argument("--controllers", metavar="LIST",
                   help="comma-separated kinds (default: compare.controllers of the scenario, "
                        f"else the paper's four, {','.join(registry.paper_names())})")
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override a scenario value, e.g. --set compare.gains.tsmc.attitude.k=300 (repeatable)")
    c.add_argument("--out", metavar="DIR", help="output directory (default: runs/<scenario>_compare/)")
    c.add_argument("--jobs", type=int, metavar="N", help="parallel processes (default: min(4, CPUs))")
    c.add_argument("--no-rrd", action="store_true", help="do not write compare.rrd")
    c.add_argument("--no-figures", action="store_true", help="do not write the PNG figures")
    c.add_argument("--seeds", type=int, metavar="N",
                   help="fly every controller on seeds 1..N: success rates (Wilson intervals), medians and quartiles, "
                        "and each compare claim judged on the same seeds by the Wilcoxon signed-rank test (one-sided, "
                        "alpha 0.05; 'not distinguishable' fails); per-flight assertions must hold on every seed. "
                        "Writes seeds.md and seeds.csv too; the .rrd, figures and table.md show the median seed")
    c.add_argument("--perturb", type=float, metavar="METRES", default=0.0,
                   help="with --seeds: also move each seed's initial position by this much (m) in a direction drawn "
                        "from the seed, e.g. 1e-9 (for scenarios where the seed draws nothing)")

    e = sub.add_parser(
        "export", help="write a flight's time series as Parquet or CSV",
        description="Write one flight's time series as a table, Parquet or CSV, with unit-suffixed column names. "
                    "From a scenario (.yaml): fly it and write every logged step at full rate (time, states, "
                    "references, errors, commanded and actual rotor speeds, wrenches, controller internals). From "
                    "an .rrd: read back the plotted series of one flight; above 10000 samples a series is stored "
                    "as its min/max envelope, so rows are not evenly spaced and NaN marks a series without a "
                    "sample at that time (docs/api.md). Exit 0, or 2 on bad input.")
    e.add_argument("source", help="scenario YAML file (fly it), or a shipped scenario's name, or qsmc .rrd file "
                                  "(read it back)")
    e.add_argument("--out", help="output file, .parquet or .csv (default: runs/<scenario>.parquet for a scenario; "
                                 "beside an .rrd, its name with .plotted.parquet, or .<flight>.plotted.parquet "
                                 "with --flight)")
    e.add_argument("--format", choices=("parquet", "csv"),
                   help="output format (default: from the --out suffix; must match a .parquet/.pq/.csv suffix)")
    e.add_argument("--force", action="store_true",
                   help="replace an existing file that is not an export of the same kind (a full-rate export by "
                        "the plotted series of an .rrd, or the other way round, or any other file)")
    e.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="scenario only: override a scenario value (repeatable)")
    e.add_argument("--controller", metavar="KIND", help="scenario only: fly this controller instead")
    e.add_argument("--flight", metavar="NAME", help=".rrd only: which flight of a compare.rrd (e.g. tsmc)")

    w = sub.add_parser("sweep", help="fly a campaign: grids and random draws over any scenario key",
                       description="Fly every flight of a sweep file (docs/sweeps.md) without .rrd files, resuming "
                                   "from the output directory's journal; write the rows (Parquet, CSV), a summary, "
                                   "envelope figures and an .rrd of the worst flights. Exit 0 if every assertion "
                                   "holds, 1 if one fails or a flight raised, 2 on bad input (nothing flown), 3 if an "
                                   "output file cannot be written.")
    w.add_argument("sweep", help="sweep YAML file, e.g. sweeps/fault_envelope.yaml, or a shipped sweep's name "
                                 "(loe_envelope_policy)")
    w.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override a value of the base scenario for every flight, e.g. --set duration=5 (repeatable)")
    w.add_argument("--out", metavar="DIR", help="output directory (default: runs/<sweep name>/)")
    w.add_argument("--jobs", type=int, metavar="N", help="worker processes (local) or CPUs of a new Ray instance "
                                                         "(default: the CPU count)")
    w.add_argument("--engine", choices=("local", "ray"), default="local", help="local process pool (default) or Ray")
    w.add_argument("--address", help="Ray cluster address (e.g. auto, 10.0.0.1:6379); default: start Ray here")
    w.add_argument("--dry-run", action="store_true", help="check the file, print the flight count and a time estimate")
    w.add_argument("--retry-errors", action="store_true", help="fly again the flights whose rows are errors")
    w.add_argument("--no-rrd", action="store_true", help="do not fly the worst flights again into .rrd files")
    w.add_argument("--no-figures", action="store_true", help="do not write the PNG figures")
    rp = sub.add_parser("report", help="regenerate docs/reproduction.md: the paper's Cases 0-3, verdicts over seeds",
                        description="Fly the paper's Cases 0-3 with the paper's four controllers (and any others "
                                    "named), with the paper gains and the equal-budget gains of tuned/, on seed 1 "
                                    "and on seeds 1..N; write docs/reproduction.md and docs/figures/ with every verdict restated "
                                    "as 'reproduced in k of N seeds'. Exit 0, 2 on bad input, 3 if a file cannot be "
                                    "written. Also: python -m qsmc.report.")
    rp.add_argument("--controllers", metavar="LIST",
                    help="comma-separated registered controllers, plug-ins included (default: "
                         "proposed,tsmc,btsmc,aibs; the paper's four must be among them: its claims are about them)")
    rp.add_argument("--seeds", type=int, default=10, metavar="N", help="seeds 1..N for the verdicts over seeds "
                                                                        "(default 10, at least 10)")
    rp.add_argument("--jobs", type=int, metavar="N", help="worker processes (default: min(4, CPUs))")
    rp.add_argument("--docs", metavar="DIR", help="docs directory (default: docs/ of the repository; runs/report/ "
                                                   "when qsmc is an installed wheel)")
    rp.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                    help="override a value in every scenario, e.g. --set compare.gains.policy.path=policies/"
                         "hover_loe_ppo.onnx (a policy's file, as compare takes it), --set duration=45 (for tests)")

    t = sub.add_parser("tune", help="tune one controller's gains with Optuna on a training file",
                       description="Tune the gains a controller declares with a search range in the registry, by "
                                   "seeded TPE, on the training flights of TRAIN.yaml (scenarios x seeds), "
                                   "minimising the mean RMSE |e_p| after settling with a penalty for a crash or "
                                   "lost control (docs/tuning.md). The study is stored in SQLite and resumes "
                                   "when run again. Writes a gains file a scenario can name, and its summary.")
    t.add_argument("train", help="training file, e.g. tuned/train.yaml")
    t.add_argument("--controller", required=True, metavar="KIND", help=f"the controller to tune: {', '.join(kinds)}")
    t.add_argument("--trials", type=int, metavar="N", help="the budget of finished trials (default: the file's)")
    t.add_argument("--out", metavar="GAINS.yaml", help="gains file (default: runs/tune_<train>/<kind>.yaml)")
    t.add_argument("--storage", metavar="DB", help="SQLite file of the study (default: the gains file with .db)")
    t.add_argument("--study", metavar="NAME", help="study name in the storage (default: the controller)")
    t.add_argument("--engine", default="local", choices=("local", "ray"), help="where the flights run")
    t.add_argument("--jobs", type=int, metavar="N", help="worker processes (local) or CPUs of a new Ray instance "
                                                         "(default: the CPU count)")
    t.add_argument("--address", metavar="ADDR", help="Ray cluster address (--engine ray)")
    t.add_argument("--set", dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                   help="override a value in every training scenario, e.g. --set duration=20 (repeatable)")
    t.add_argument("-q", "--quiet", action="store_true", help="no line per trial")
    return p


def _wrap(text: str, width: int = 66, indent: int = 12) -> str:
    import textwrap

    return ("\n" + " " * indent).join(textwrap.wrap(text, width))


class _Signals:
    """SIGINT and SIGTERM raise KeyboardInterrupt and are remembered: once one came, whatever unwinds
    (a KeyboardInterrupt, or e.g. the ImportError a C extension makes of one mid-import) is the interrupt."""

    received = False

    @classmethod
    def handler(cls, signum, frame) -> None:
        cls.received = True
        raise KeyboardInterrupt

    @classmethod
    @contextlib.contextmanager
    def installed(cls):
        cls.received = False
        if threading.current_thread() is not threading.main_thread():  # signal.signal works only there
            yield
            return
        old = {s: signal.signal(s, cls.handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)


def main(argv: list[str] | None = None) -> int:
    args = argparse.Namespace()
    try:
        with _Signals.installed():
            try:
                try:
                    parser = _parser()
                except BadInput as e:  # an installed plug-in's entry point is misnamed (controllers.registry)
                    print(f"qsmc: {e}", file=sys.stderr)
                    return EXIT_BAD_INPUT
                args = parser.parse_args(argv)
                from .scenario import ScenarioError, one_line

                try:
                    if args.command == "sweep":
                        from .campaign import cmd_sweep

                        return cmd_sweep(args)
                    return {"run": commands.cmd_run, "compare": commands.cmd_compare, "export": commands.cmd_export,
                            "tune": commands.cmd_tune, "report": commands.cmd_report}[args.command](args)
                except (ScenarioError, BadInput) as e:
                    print(f"qsmc: {one_line(str(e))}", file=sys.stderr)
                    return EXIT_BAD_INPUT
                except output.OutputError as e:  # the results are printed; nothing is left under the name
                    print(f"qsmc: {one_line(str(e))}", file=sys.stderr)
                    return EXIT_OUTPUT
            except BaseException:
                if not _Signals.received:
                    raise
                raise KeyboardInterrupt from None
    except KeyboardInterrupt:
        written = getattr(args, "written", None)
        print(f"\nqsmc: interrupted; {f'{written} is complete' if written else 'no output file was written'}",
              file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
