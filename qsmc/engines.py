"""Engines: fly many flights and yield one row of numbers per flight as each one finishes.

Two engines with one interface: `LocalEngine` (a pool of worker processes on this machine, the default)
and `RayEngine` (tasks on a Ray cluster, the optional ``cluster`` extra). Both fly each flight with
`fly`, so the same flights give the same rows on either (all but ``wall_time``). `qsmc sweep` is built on
them, and so can anything else that needs many flights (e.g. tuning)::

    from qsmc import engines, scenario
    sc = scenario.load("scenarios/hexagon_fault.yaml", ["duration=20"])
    specs = [engines.FlightSpec.of(sc, kind) for kind in ("proposed", "tsmc")]
    with engines.make("local", jobs=2) as engine:      # or engines.make("ray", address="auto")
        for spec, row in engine.run(specs):             # in the order they finish
            print(spec.kind, row["success"], row["rmse_post"])

A flight that raises becomes a row with ``error`` set (its metrics NaN); a worker process that dies
(killed, out of memory) is replaced and its flight flown once more, then recorded as an error.
Flights run without an .rrd, in the compiled loop where it can fly them, in worker processes that
live for the whole run (imports are paid once per worker, not per flight).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import resource
import signal
import socket
import sys
import time
import traceback
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Iterator

from .scenario import Scenario

if TYPE_CHECKING:
    from .config import ScenarioConfig

ROW_VERSION = 1  # part of every flight key: change it when the numbers in a row change meaning
# keys of the resolved scenario that do not change a flight or its row (left out of the flight key)
_NOT_FLOWN = ("name", "description", "output", "assertions")
_NOT_FLOWN_COMPARE = ("controllers", "assertions", "gains")  # gains: scenario.for_controller moved them to `controller`


def metric_names() -> tuple[str, ...]:
    """The metrics in every row: the `qsmc compare` table's (compare.table_row), the largest tilt and the detector's
    decision (metrics.DETECTOR_METRICS: nan without a detector)."""
    from . import compare, metrics

    return compare.COLUMNS + compare.EXTRA + ("max_tilt",) + metrics.DETECTOR_METRICS


RESULT_FIELDS = ("success", "crashed", "lost", "crash_kind", "crash_reason", "loop", "error")  # + metrics, wall_time


def row_problem(row: dict) -> str | None:
    """Why `row` is not a row of `fly` (a journal line of the right JSON but the wrong shape), or None."""
    flags, texts = ("success", "crashed", "lost"), ("crash_kind", "crash_reason", "loop", "error")
    for k in (*flags, *texts, *metric_names(), "wall_time"):
        if k not in row:
            return f"its row has no {k!r}"
    for k in flags:
        if not isinstance(row[k], bool):
            return f"its row's {k!r} is not true or false"
    for k in texts:
        if row[k] is not None and not isinstance(row[k], str):
            return f"its row's {k!r} is not a string"
    for k in (*metric_names(), "wall_time"):
        if isinstance(row[k], bool) or not isinstance(row[k], (int, float)):
            return f"its row's {k!r} is not a number"
    return None


def flight_key(cfg: dict) -> str:
    """A hash of everything in a resolved flight scenario that changes its row."""
    cfg = cfg.thaw() if hasattr(cfg, "thaw") else cfg  # plain dicts and lists, as JSON has them
    flown = {k: v for k, v in cfg.items() if k not in _NOT_FLOWN}
    flown["compare"] = {k: v for k, v in cfg["compare"].items() if k not in _NOT_FLOWN_COMPARE}
    text = json.dumps([ROW_VERSION, flown], sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


@dataclass(frozen=True)
class FlightSpec:
    """One flight: a resolved scenario whose ``controller`` block is the one flown, and its key."""

    scenario: Scenario
    key: str

    @property
    def kind(self) -> str:
        return self.scenario.cfg.controller.kind

    @classmethod
    def of(cls, sc: Scenario, kind: str | None = None) -> "FlightSpec":
        """The flight of `kind` (default: the scenario's own controller) on `sc`, with the gains
        `qsmc compare` gives it (scenario.for_controller)."""
        from .scenario import for_controller

        fsc = for_controller(sc, kind) if kind is not None else sc
        return cls(fsc, flight_key(fsc.cfg))


def fly(spec: FlightSpec) -> dict:
    """Fly one flight without an .rrd and reduce it to its row; an exception becomes the row's ``error``."""
    t0 = time.perf_counter()
    try:
        from . import sim

        row = measure(sim.simulate(sim.setup(spec.scenario)), spec.scenario.cfg)
    except Exception as e:  # noqa: BLE001 - the sweep goes on; the row says what happened
        row = error_row(f"{type(e).__name__}: {e} ({_where(e)})")
    row["wall_time"] = time.perf_counter() - t0
    return row


def measure(log, cfg: ScenarioConfig) -> dict:
    """The row of a flown log (without wall_time): success, crash, the metrics of `metric_names`."""
    from . import compare, metrics

    windows = metrics.Windows(log)
    table, _ = compare.table_row(log, cfg, windows)
    row = {"crashed": log.crash_time is not None, "lost": not math.isinf(table["lost_time"]),
           "crash_kind": log.crash_kind, "crash_reason": log.crash_reason, "loop": log.loop, "error": None}
    row["success"] = not row["crashed"] and not row["lost"]
    row.update({k: float(table[k]) for k in compare.COLUMNS + compare.EXTRA})
    row["max_tilt"] = windows.metric("max_tilt")
    row.update({k: windows.metric(k) for k in metrics.DETECTOR_METRICS})
    return row


def error_row(message: str) -> dict:
    from .scenario import one_line

    row = {"success": False, "crashed": False, "lost": False, "crash_kind": None, "crash_reason": None,
           "loop": None, "error": one_line(message)}
    row.update({k: math.nan for k in metric_names()})
    return row


def _where(e: BaseException) -> str:
    frame = traceback.extract_tb(e.__traceback__)[-1] if e.__traceback__ else None
    return f"{Path(frame.filename).name}:{frame.lineno}" if frame else "?"


def _rss_mb() -> float:
    """This process's peak resident memory, MB: VmHWM of /proc/self/status where there is one. Not ru_maxrss
    there: Linux carries the peak of the process image an exec replaced into it, so a worker exec'd by a big
    process (Ray's raylet, a benchmark) would report its parent's size."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / (1024.0 if sys.platform != "darwin" else 1024.0**2)


def code_digest() -> str:
    """A hash of qsmc's sources and the MuJoCo version: two processes with equal digests fly alike."""
    import mujoco

    h = hashlib.sha256(mujoco.__version__.encode())
    root = Path(__file__).resolve().parent
    for p in sorted(root.rglob("*")):
        if p.suffix in (".py", ".c", ".xml") and p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


class Engine:
    """What every engine offers: `run` (flights in, (spec, row) out as they finish), `close`, and
    `worker_rss` (peak resident memory per worker in MB, as reported with each row)."""

    name = "engine"
    processes = 1

    def __init__(self) -> None:
        self.worker_rss: dict[str, float] = {}

    def run(self, specs: Iterable[FlightSpec]) -> Iterator[tuple[FlightSpec, dict]]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> "Engine":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make(name: str = "local", jobs: int | None = None, address: str | None = None) -> Engine:
    """The engine called `name`: "local" (`jobs` processes) or "ray" (`address` of a cluster, or a new
    local Ray instance with `jobs` CPUs)."""
    if name == "local":
        return LocalEngine(jobs)
    if name == "ray":
        return RayEngine(address, jobs)
    raise ValueError(f"unknown engine {name!r}; expected local or ray")


def default_jobs() -> int:
    return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------- local process pool
def _start_method() -> str:
    """How to start worker processes: fork where that is safe (a forked worker starts with this process's
    imports), else spawn (a fresh interpreter that imports everything again).

    fork copies only the calling thread, so it is used on Linux only, with no other Python thread and before
    Rerun (whose import starts native threads) is loaded. MuJoCo starts no threads of its own; NumPy's BLAS
    threads are made safe across fork by BLAS itself (pthread_atfork).
    """
    import multiprocessing
    import threading

    if sys.platform != "linux" or "fork" not in multiprocessing.get_all_start_methods():
        return "spawn"
    if threading.active_count() > 1 or "rerun" in sys.modules:
        return "spawn"
    return "fork"


def _call(task, item):
    """`task(item)` in a worker; an exception comes back as the result (re-raised by the caller)."""
    try:
        return task(item)
    except Exception as e:  # noqa: BLE001 - the caller decides
        return e


def _serve(conn, parent: int) -> None:
    """A worker: fly each spec it is sent (or run the task sent with it), answer (result, peak RSS); stop on
    None or when the parent is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it ends the workers
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    while True:
        while not conn.poll(1.0):
            if os.getppid() != parent:  # the parent died (SIGKILL): do not linger
                return
        try:
            spec = conn.recv()
        except EOFError:
            return
        if spec is None:
            return
        task, spec = spec
        row = fly(spec) if task is None else _call(task, spec)
        try:
            conn.send((row, _rss_mb()))
        except (BrokenPipeError, ConnectionResetError):  # the parent stopped listening (interrupted): no traceback
            return
        except Exception as e:  # noqa: BLE001 - a result that does not pickle
            try:
                conn.send((RuntimeError(f"{type(e).__name__}: {e}"), _rss_mb()))
            except (BrokenPipeError, ConnectionResetError):
                return


class LocalEngine(Engine):
    """Worker processes on this machine, each flying one flight at a time. They live until `close` (the
    `with` block's end), so a tuning study's batches, each one `run`, reuse them instead of forking anew.

    Workers are forked where that is safe (they start with this process's imports; see
    `_start_method`), else spawned. Rows come back through a pipe (a few hundred bytes each).
    """

    name = "local"

    def __init__(self, jobs: int | None = None) -> None:
        super().__init__()
        self.processes = jobs or default_jobs()
        if self.processes < 1:
            raise ValueError("jobs must be at least 1")
        self._idle: list = []  # (conn, process) of workers kept between runs, until close()
        self._flying: dict = {}  # the current run's workers: conn -> [process, spec it flies or None]

    def run(self, specs: Iterable[FlightSpec], task=None) -> Iterator[tuple[FlightSpec, dict]]:
        """Fly `specs`, yielding (spec, row) as each finishes. With `task` (a module-level function, sent by
        reference), each item of `specs` is anything picklable and the worker returns ``task(item)`` instead
        of a row: an exception it raises comes back as the result, a worker that dies twice on an item comes
        back as an `error_row`. `qsmc compare` flies its flights and draws its figures this way."""
        import multiprocessing
        import warnings
        from multiprocessing.connection import wait

        todo = deque(specs)
        if not todo:
            return
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", r"This process .* is multi-threaded", DeprecationWarning)
            ctx = multiprocessing.get_context(_start_method())
        self._flying = workers = {}
        deaths: dict[str, int] = {}  # key -> how many workers died flying it

        def start() -> None:
            parent_conn, child_conn = ctx.Pipe()
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", r"This process .* is multi-threaded", DeprecationWarning)
                p = ctx.Process(target=_serve, args=(child_conn, os.getpid()), daemon=True)
                p.start()
            child_conn.close()
            workers[parent_conn] = [p, None]

        def feed(conn) -> None:
            if todo:
                spec = todo.popleft()
                workers[conn][1] = spec
                conn.send((task, spec))
            else:
                workers[conn][1] = None

        try:
            while self._idle and len(workers) < min(self.processes, len(todo)):  # the last run's workers
                conn, p = self._idle.pop()
                if p.is_alive():
                    workers[conn] = [p, None]
                else:
                    p.join()
                    conn.close()
            while len(workers) < min(self.processes, len(todo)):
                start()
            for conn in list(workers):
                feed(conn)
            while any(w[1] is not None for w in workers.values()):
                busy = {conn: w for conn, w in workers.items() if w[1] is not None}
                ready = wait(list(busy) + [w[0].sentinel for w in busy.values()])
                for conn, (proc, spec) in busy.items():
                    if conn not in ready and proc.sentinel not in ready:
                        continue
                    try:
                        row, rss = conn.recv() if conn.poll() else (None, None)
                    except (EOFError, OSError):
                        row = None
                    if row is not None:
                        self.worker_rss[f"{socket.gethostname()}:{proc.pid}"] = rss
                        feed(conn)
                        yield spec, row
                        continue
                    if proc.is_alive() and proc.sentinel not in ready:
                        continue
                    # the worker died while flying `spec`: replace it, fly the flight once more
                    proc.join()
                    del workers[conn]
                    conn.close()
                    key = spec.key if task is None else id(spec)
                    deaths[key] = deaths.get(key, 0) + 1
                    if deaths[key] < 2:
                        todo.appendleft(spec)
                    if todo:
                        start()
                        feed(list(workers)[-1])
                    if deaths[key] >= 2:
                        yield spec, error_row(f"the worker process died twice flying this flight "
                                              f"({_exit_text(proc.exitcode)})")
        finally:  # idle workers wait for the next run (a study's next batch); busy ones (Ctrl-C, an abandoned
            for conn, (proc, spec) in list(workers.items()):  # run) are ended: their flights are not wanted
                if spec is None and proc.is_alive():
                    self._idle.append((conn, proc))
                    del workers[conn]
                else:
                    with contextlib.suppress(OSError, ValueError):
                        proc.terminate()
            self._end(list(workers.items()))

    def results(self, items: list, task) -> list:
        """``task(item)`` for every item of `items` on the workers (`run` with `task`), in the order of `items`: a
        task's exception is raised here, a worker that died twice on an item raises RuntimeError."""
        import contextlib

        out: dict[int, object] = {}
        with contextlib.closing(self.run(items, task=task)) as done:
            for item, result in done:
                if isinstance(result, BaseException):
                    raise result
                if isinstance(result, dict) and "error" in result:  # error_row: the worker died twice
                    raise RuntimeError(result["error"])
                out[id(item)] = result
        return [out[id(item)] for item in items]

    def close(self) -> None:
        """End the workers kept between runs."""
        idle, self._idle = self._idle, []
        for conn, _ in idle:
            with contextlib.suppress(OSError, ValueError):
                conn.send(None)
        self._end([(conn, (proc, None)) for conn, proc in idle])

    @staticmethod
    def _end(workers: list) -> None:
        for conn, (proc, _) in workers:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


# --------------------------------------------------------------------------- Ray
def _ray_fly(spec: FlightSpec) -> tuple[dict, float, str]:
    """`fly` as a Ray task: the row, the worker's peak RSS and where it ran."""
    return fly(spec), _rss_mb(), f"{socket.gethostname()}:{os.getpid()}"


def _ray_probe() -> tuple[str, str, str | None]:
    from . import kernel

    return socket.gethostname(), code_digest(), kernel.unavailable()


REACH_TIMEOUT = 5.0  # s: how long a cluster's address may take to accept a connection


def _check_reachable(address: str) -> None:
    """RuntimeError (one line) unless something accepts connections at the Ray address `address` ("auto",
    "host:port") within REACH_TIMEOUT: ray.init retries an unreachable address for minutes."""
    if "://" in address:  # Ray Client (ray://host:port): its own connection timeout
        return
    try:
        from ray._private.services import canonicalize_bootstrap_address_or_die

        resolved = canonicalize_bootstrap_address_or_die(address)
    except ImportError:  # another Ray: let ray.init find it
        return
    except (ConnectionError, ValueError) as e:
        raise RuntimeError(f"--address {address}: {str(e).strip().splitlines()[0]}") from None
    host, _, port = resolved.rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=REACH_TIMEOUT):
            pass
    except (OSError, ValueError) as e:
        why = "no answer within %g s" % REACH_TIMEOUT if isinstance(e, socket.timeout) else (
            getattr(e, "strerror", None) or str(e))
        raise RuntimeError(f"--address {address}: no Ray cluster at {resolved}: {why} "
                           "(is `ray start --head` running there?)") from None


@contextlib.contextmanager
def _own_signal_handlers():
    """ray.init installs a SIGTERM handler of its own (sys.exit(15), then Ray's C++ crash dump as the process
    ends): keep qsmc's, so SIGTERM is an interrupt like Ctrl-C (exit 130, Ray shut down, nothing left)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            if h is not None:
                signal.signal(s, h)


class RayEngine(Engine):
    """Ray tasks, one CPU each, on an existing cluster (`address`, e.g. "auto" or "10.0.0.1:6379") or on a
    Ray instance started here for the run (`address` None, `jobs` CPUs).

    Every node must import the same qsmc (checked before the first flight: a digest of its sources).
    At most two flights per CPU are in flight at once, so rows stream back and an interrupt loses little.
    A task whose worker dies is retried once by Ray, then recorded as an error row.
    """

    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None) -> None:
        super().__init__()
        try:
            import ray
        except ImportError:
            raise RuntimeError("the ray engine needs Ray: pip install 'qsmc[cluster]'") from None
        self._ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            kw = dict(include_dashboard=False, logging_level="WARNING", log_to_driver=True)
            if address is None:  # a Ray of our own, even if a cluster already runs on this machine (or
                kw["num_cpus"] = jobs or default_jobs()  # RAY_ADDRESS names one): "local" starts a new one
            else:
                _check_reachable(address)
            with _own_signal_handlers():
                ray.init(address="local" if address is None else address, **kw)
        self._fly = ray.remote(num_cpus=1, max_retries=1)(_ray_fly)
        self.processes = int(ray.cluster_resources().get("CPU", 1))
        self.nodes = self._check_nodes()

    def _check_nodes(self) -> list[str]:
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        ray = self._ray
        probe = ray.remote(num_cpus=0)(_ray_probe)
        alive = [n for n in ray.nodes() if n.get("Alive")]
        refs = [probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False)).remote()
                for n in alive]
        here = code_digest()
        out = []
        for n, ref in zip(alive, refs):
            try:
                host, digest, why = ray.get(ref, timeout=120)
            except Exception as e:  # noqa: BLE001
                raise RuntimeError(f"Ray node {n['NodeManagerAddress']} cannot run qsmc: "
                                   f"{str(e).strip().splitlines()[-1]} (install qsmc on every node; docs/sweeps.md)") from None
            if digest != here:
                raise RuntimeError(f"Ray node {n['NodeManagerAddress']} ({host}) runs a different qsmc or MuJoCo "
                                   f"(source digest {digest}, here {here}); install the same qsmc on every node")
            out.append(f"{n['NodeManagerAddress']} ({n.get('Resources', {}).get('CPU', 0):g} CPU"
                       f"{', Python loop: ' + why if why else ''})")
        return out

    def run(self, specs: Iterable[FlightSpec]) -> Iterator[tuple[FlightSpec, dict]]:
        ray = self._ray
        todo = deque(specs)
        window = max(2, 2 * self.processes)
        pending: dict = {}
        try:
            while todo or pending:
                while todo and len(pending) < window:
                    spec = todo.popleft()
                    pending[self._fly.remote(spec)] = spec
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    spec = pending.pop(ref)
                    try:
                        row, rss, where = ray.get(ref)
                        self.worker_rss[where] = rss
                    except Exception as e:  # noqa: BLE001 - a worker that died twice, a node lost
                        row = error_row(f"Ray task failed: {type(e).__name__}: "
                                        f"{str(e).strip().splitlines()[0] if str(e).strip() else ''}")
                    yield spec, row
        finally:  # no ray.cancel: it races the reply of a task that is just ending and aborts the driver in Ray's
            pending.clear()  # C++ (task_manager.cc "Tried to complete task that was not pending", exit 1), with
            # force=True or without (ray-project/ray#54798 fixed one such race, not this one). Ending the driver
            # (close: ray.shutdown) ends its job, and Ray kills the job's workers, on its own instance or a cluster

    def close(self) -> None:
        if self._own and self._ray.is_initialized():
            self._ray.shutdown()
            self._own = False


def describe(engine: Engine) -> str:
    if isinstance(engine, RayEngine):
        return f"Ray, {engine.processes} CPUs on {len(engine.nodes)} node{'s' if len(engine.nodes) != 1 else ''}"
    return f"{engine.processes} local process{'es' if engine.processes != 1 else ''}"

