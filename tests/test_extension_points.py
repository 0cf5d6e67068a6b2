"""The extension points (issue 21.1-21.2, 22.1-22.2): the compiled loop refuses what its C does not implement, each
kind declares itself once, and a plug-in controller installs and flies by its entry point's name."""

from __future__ import annotations

import dataclasses
import gc
import math
from pathlib import Path

import pytest

from qsmc import kernel, rotor_faults, scenario, sim, trajectories
from qsmc.controllers import registry
from qsmc.controllers.cascade import Cascade
from qsmc.profiles import Constant

ROOT = Path(__file__).resolve().parent.parent
FAULT = ROOT / "scenarios" / "hexagon_fault.yaml"
needs_kernel = pytest.mark.skipif(kernel.unavailable() is not None, reason=str(kernel.unavailable()))


# --------------------------------------------------------------------------- 21.1: the half-done states
@pytest.fixture
def rebuilt(monkeypatch):
    """`rebuilt()`: as if `python -m qsmc.kernel --write-header` had run on the changed declarations and the
    extension had been rebuilt from that header with _kernel.c unchanged (so its layout digest is the new one)."""

    def rebuild() -> None:
        kernel.layout_digest.cache_clear()
        monkeypatch.setattr(kernel._kernel, "LAYOUT", kernel.layout_digest())
        assert kernel.unavailable() is None

    yield rebuild
    kernel.layout_digest.cache_clear()
    gc.collect()  # the test's own classes leave Cascade.__subclasses__() and the header


def _python_with_reason(s: sim.Setup, *words: str, loop: str = "python") -> None:
    """The part flies in Python, never in C: the flight in the Python loop, or, for a controller, the controller in
    Python on the compiled plant (loop "plant", qsmc/plantloop.py)."""
    log = sim.simulate(s)
    assert log.loop == loop, "the compiled loop flew a part its C does not implement"
    for w in words:
        assert w in log.loop_note, log.loop_note
    with pytest.raises(kernel.Unsupported):
        sim.simulate(s, loop="compiled")


@needs_kernel
def test_a_fault_kind_declared_in_python_only_flies_in_python(monkeypatch, rebuilt) -> None:
    """Issue 21.1: the new kind was ignored (effectiveness 1.0, 'compiled loop')."""
    code = max(k.code for k in rotor_faults.FAULTS.values()) + 1
    monkeypatch.setitem(rotor_faults.FAULTS, "degradation",
                        rotor_faults.FaultKind("degradation", code, "degradation", "k", (0.0, 1.0)))
    assert f"#define FAULT_DEGRADATION {code}" in kernel.layout_header()
    rebuilt()
    s = sim.setup(scenario.load(FAULT, ["duration=1", "faults.rotors=[{rotor: 2, kind: stuck, start: 0.5}]"]))
    s.rotor_faults = rotor_faults.FaultSet([rotor_faults.RotorFault(1, "degradation", 0.5, math.inf, Constant(0.3))],
                                           s.rotor_faults.omega_max)
    _python_with_reason(s, "rotor fault degradation", f"FAULT_DEGRADATION = {code}", "fault_step()")


class PIDAxis:
    """A PID position law, declared for the compiled loop but not written in _kernel.c."""

    LAW_ID = 0  # set to the next free number by the test
    PARAMS = ("kp", "ki", "kd")
    STATE = ("integral",)
    __slots__ = PARAMS + STATE

    def __init__(self, kp: float = 4.0, ki: float = 0.5, kd: float = 3.0) -> None:
        self.kp, self.ki, self.kd, self.integral = kp, ki, kd, 0.0

    def step(self, e: float, de: float, dd_ref: float, dt: float, hold: bool) -> float:
        if not hold:
            self.integral += e * dt
        return dd_ref - self.kp * e - self.ki * self.integral - self.kd * de


@needs_kernel
def test_a_law_declared_for_the_compiled_loop_but_not_written_in_c_flies_in_python(rebuilt) -> None:
    """Issue 21.1: the new law fell through to `return NAN` and the drone never left the floor ('compiled loop')."""
    from qsmc.controllers.proposed import Proposed

    law = type("PIDAxis", (PIDAxis,), {"LAW_ID": max(c.LAW_ID for c in kernel.compiled_laws()) + 1,
                                       "__slots__": ()})
    pid = type("PID", (Cascade,), {
        "__module__": "qsmc.controllers.pid", "name": "pid", "LAWS": (law,) * 3 + Proposed.LAWS[3:],
        "TELEMETRY": {"i_x": "px.integral", "i_y": "py.integral", "i_z": "pz.integral"}})
    assert pid in kernel.compiled_controllers() and f"#define LAW_PID {law.LAW_ID}" in kernel.layout_header()
    rebuilt()
    s = sim.setup(scenario.load(FAULT, ["duration=1"]))
    ctrl = object.__new__(pid)
    for name in kernel.CASCADE_FIELDS + Cascade.AXES[3:]:
        setattr(ctrl, name, getattr(s.controller, name))
    ctrl.px, ctrl.py, ctrl.pz = law(), law(), law(kp=10.0)
    ctrl.telemetry = [0.0] * 3
    s.controller = ctrl
    _python_with_reason(s, "axis law PIDAxis (px)", f"LAW_PID = {law.LAW_ID}", "position_law()", loop="plant")
    del s, ctrl, pid, law


@dataclasses.dataclass
class Lemniscate:
    """Bernoulli's lemniscate at a constant altitude: declared for the compiled loop, not written in _kernel.c."""

    KERNEL_ID = 0  # set to the next free number by the test
    KERNEL_PARAMS = ("a", "omega", "altitude")
    KERNEL_DERIVED = ("yaw",)
    a: float = 1.0  # m
    omega: float = 0.3  # rad/s
    altitude: float = 0.5  # m
    yaw: trajectories.YawSteps = dataclasses.field(default_factory=trajectories.YawSteps)

    def __call__(self, t: float) -> trajectories.Ref:
        s, c = math.sin(self.omega * t), math.cos(self.omega * t)
        d = 1.0 + s * s
        return (self.a * c / d, self.a * s * c / d, self.altitude, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self.yaw(t), 0.0)


@needs_kernel
def test_a_trajectory_declared_for_the_compiled_loop_but_not_written_in_c_flies_in_python(monkeypatch, rebuilt) -> None:
    """Issue 21.1: the new kind was read as waypoints with wp_n = 0 (the reference jumped to (20, 60, 0))."""
    code = max(c.KERNEL_ID for c in kernel.trajectory_kinds()) + 1
    monkeypatch.setattr(Lemniscate, "KERNEL_ID", code)
    monkeypatch.setattr(trajectories, "Lemniscate", Lemniscate, raising=False)
    assert f"#define TRAJ_LEMNISCATE {code}" in kernel.layout_header()
    rebuilt()
    s = sim.setup(scenario.load(FAULT, ["duration=1"]))
    s.trajectory = Lemniscate()
    _python_with_reason(s, "trajectory Lemniscate", f"TRAJ_LEMNISCATE = {code}", "trajectory()")


@needs_kernel
def test_the_c_switches_implement_exactly_the_declared_codes() -> None:
    """implemented() runs _kernel.c's switches: every code qsmc declares is implemented, and a code nobody declared
    reaches the default: branch (which must set ERR_UNIMPLEMENTED, else it would be reported as implemented)."""
    impl = kernel.implemented()
    assert impl["profile"] == {c.KERNEL_ID for c in kernel.profile_terms()}
    assert impl["trajectory"] == {c.KERNEL_ID for c in kernel.trajectory_kinds()}
    assert impl["fault"] == {k.code for k in rotor_faults.FAULTS.values()}
    ctrls = kernel.compiled_controllers()
    assert impl["position_law"] == {law.LAW_ID for c in ctrls for law in c.LAWS[:3]}
    assert impl["attitude_law"] == {law.LAW_ID for c in ctrls for law in c.LAWS[3:]}
    assert all(kernel.MAX_CODE - 1 not in codes for codes in impl.values())


# --------------------------------------------------------------------------- 21.2: each kind declares itself once
def test_the_fault_kinds_labels_and_key_rules_come_from_rotor_faults() -> None:
    from qsmc import rerun_log
    from qsmc.scenario import schema

    assert not hasattr(rerun_log, "_FAULT_BITS")
    assert rotor_faults.BIT == {k.name: 1 << k.code for k in rotor_faults.FAULTS.values()}
    assert tuple(schema.ROTOR_FAULT.fields["kind"].choices) == tuple(rotor_faults.FAULTS)
    for kind in rotor_faults.FAULTS.values():  # a kind that takes no profile refuses one; one that takes it needs it
        base = ["faults.onset=1", f"faults.rotors=[{{rotor: 1, kind: {kind.name}}}]"]
        if kind.value is None:
            with pytest.raises(scenario.ScenarioError, match=f"a {kind.name} fault takes no k"):
                scenario.load(FAULT, base[:1] + [f"faults.rotors=[{{rotor: 1, kind: {kind.name}, k: 0.5}}]"])
            scenario.load(FAULT, base)
        else:
            with pytest.raises(scenario.ScenarioError, match=f"a {kind.name} fault needs {kind.value}"):
                scenario.load(FAULT, base)


def test_built_in_controllers_are_found_in_the_package_and_the_paper_flag_names_the_four() -> None:
    """Issue 21.2: `registry._BUILTIN` listed the modules and doubled as the paper's four (compare's default)."""
    import importlib
    import pkgutil

    from qsmc import controllers
    from qsmc.scenario import schema

    assert not hasattr(registry, "_BUILTIN")
    modules = {f"qsmc.controllers.{m.name}" for m in pkgutil.iter_modules(controllers.__path__)}
    for name in modules:  # whatever each module registers, under any variable name
        importlib.import_module(name)
    registering = {n for n, e in registry.entries().items() if e.module in modules}
    assert registering and set(registry.builtin_names()) == registering
    paper = registry.paper_names()
    assert len(paper) == 4 and [registry.get(n).paper for n in paper] == [1, 2, 3, 4]
    assert tuple(schema.COMPARE.fields["controllers"].default) == paper
    extra = registry.register(registry.Entry(name="pd_extra", title="x", factory=lambda v, g, y=0.0: None, gains={}))
    try:  # a controller that is not one of the paper's four does not join compare's default set
        assert registry.paper_names() == paper
    finally:
        registry.unregister(extra.name)


# --------------------------------------------------------------------------- 22.1-22.2: plug-ins by entry point
import os  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

CASE0 = ROOT / "scenarios" / "case0_hexagon_nofault.yaml"
TEMPLATE = ROOT / "qsmc" / "controllers" / "controller_template.py"


def _qsmc(site: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, "-m", "qsmc", *args], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=300)


def _installed(tmp_path: Path, entry_points: str, modules: dict[str, str], dist: str = "my-ctl") -> Path:
    """A distribution's metadata and modules in a folder of its own (what pip writes, without pip)."""
    site = tmp_path / "site"
    for name, text in modules.items():
        (site / name).parent.mkdir(parents=True, exist_ok=True)
        (site / name).write_text(text)
    info = site / f"{dist.replace('-', '_')}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[qsmc.controllers]\n{entry_points}\n")
    return site


def _wheel(path: Path, dist: str, files: dict[str, str], entry_points: str) -> Path:
    """A tiny wheel (PEP 427: a zip with the package and its .dist-info), so that pip installs it without a build
    backend (the test extra has no `wheel`)."""
    import base64
    import hashlib
    import zipfile

    info = f"{dist.replace('-', '_')}-0.1.dist-info"
    files = {**files, f"{info}/METADATA": f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n",
             f"{info}/WHEEL": "Wheel-Version: 1.0\nGenerator: qsmc-tests\nRoot-Is-Purelib: true\nTag: py3-none-any\n",
             f"{info}/entry_points.txt": f"[qsmc.controllers]\n{entry_points}\n"}
    record = [f"{name},sha256={base64.urlsafe_b64encode(hashlib.sha256(text.encode()).digest()).rstrip(b'=').decode()}"
              f",{len(text.encode())}" for name, text in files.items()] + [f"{info}/RECORD,,"]
    whl = path / f"{dist.replace('-', '_')}-0.1-py3-none-any.whl"
    with zipfile.ZipFile(whl, "w") as z:
        for name, text in files.items():
            z.writestr(name, text)
        z.writestr(f"{info}/RECORD", "\n".join(record) + "\n")
    return whl


@pytest.mark.slow
def test_the_template_copied_as_is_installs_with_pip_and_flies_by_its_entry_point(tmp_path) -> None:
    """Issue 22.1: a literal copy of the template failed with 'attempted relative import beyond top-level package'."""
    whl = _wheel(tmp_path, "my-ctl", {"my_ctl/__init__.py": "", "my_ctl/controller.py": TEMPLATE.read_text()},
                 "template = my_ctl.controller:ENTRY")  # the template as it is
    site = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--no-build-isolation",
                           "--disable-pip-version-check", "-q", "--target", str(site), str(whl)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (site / "my_ctl" / "controller.py").read_text() == TEMPLATE.read_text()
    r = _qsmc(site, "run", str(CASE0), "--controller", "template", "--no-rrd", "-q", "--set", "duration=3",
              cwd=tmp_path)
    assert r.returncode in (0, 1), r.stderr  # 1: 3 s end before Case 0's assertion windows (t >= 10 s)
    assert "case0_hexagon_nofault: template, 3.00 s flown" in r.stdout and "compiled plant, Python controller" in r.stdout, \
        r.stdout
    assert "Traceback" not in r.stderr and "Error" not in r.stderr, r.stderr


def _template_named(name: str) -> str:
    return TEMPLATE.read_text().replace('name="template"', f'name="{name}"')


@pytest.mark.parametrize("entry_point, module, names", [
    ("mine = my_ctl:ENTRY", _template_named("mine2"), ("'mine'", "'mine2'")),  # an Entry of another name
    ("mine = my_ctl", _template_named("mine2") + "\nfrom qsmc.controllers import register\nregister(ENTRY)\n",
     ("'mine'", "'mine2'")),  # a module that registers another name
    ("tsmc = my_ctl:ENTRY", _template_named("tsmc"), ("'tsmc'", "built-in")),  # a built-in's name
    ("mine = my_ctl", _template_named("tsmc") + "\nfrom qsmc.controllers import register\nregister(ENTRY)\n",
     ("'mine'", "'tsmc'", "built-in")),
])
def test_a_misnamed_plugin_is_one_line_naming_the_distribution_and_both_names(tmp_path, entry_point, module,
                                                                              names) -> None:
    """Issue 22.2: the entry point's name was ignored; a clash with a built-in was dropped silently."""
    site = _installed(tmp_path, entry_point, {"my_ctl/__init__.py": module})
    r = _qsmc(site, "run", str(CASE0), "--controller", entry_point.split(" ")[0], "--no-rrd", "-q", cwd=tmp_path)
    assert r.returncode == 2 and r.stdout == "", (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for word in ("'my-ctl'", *names):
        assert word in lines[0], lines[0]


def test_a_broken_plugin_adds_no_line_to_other_errors_and_is_named_when_asked_for(tmp_path) -> None:
    """Issue 23.9: a plug-in that fails to import added a second line to every error."""
    site = _installed(tmp_path, "broken = my_ctl:ENTRY", {"my_ctl/__init__.py": "import no_such_module_here\n"})
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: -1\n")
    r = _qsmc(site, "run", str(bad), "--no-rrd", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "plug-in" not in r.stderr and "failed to load" not in r.stderr and "duration" in r.stderr
    r = _qsmc(site, "run", str(CASE0), "--controller", "broken", "--no-rrd", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "unknown controller 'broken'" in r.stderr and "failed to load" in r.stderr and "my-ctl" in r.stderr \
        and "ModuleNotFoundError" in r.stderr


# --------------------------------------------------------------------------- 21.3-21.4 (parts)
def _imports(path: Path, package: str) -> set[str]:
    """The qsmc modules a module imports anywhere in it (function-level imports too: a lazy import is still a cycle)."""
    import ast

    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            target = ".".join(base + ([node.module] if node.module else []))
            out |= {f"{target}.{a.name}" for a in node.names} | {target}
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
    return out


def test_the_scenario_modules_import_each_other_one_way() -> None:
    """Issue 21.3: scenario/loading.py imported overrides.py, which imported loading.py back (lazily)."""
    folder = ROOT / "qsmc" / "scenario"
    mods = {f"qsmc.scenario.{p.stem}": p for p in folder.glob("*.py") if p.stem not in ("__init__", "__main__")}
    deps = {m: _imports(p, "qsmc.scenario") & set(mods) - {m} for m, p in mods.items()}

    def reaches(a: str, b: str, seen: set) -> bool:
        return any(d == b or (d not in seen and not seen.add(d) and reaches(d, b, seen)) for d in deps[a])

    cycles = sorted((a, b) for a in mods for b in deps[a] if reaches(b, a, set()))
    assert not cycles, cycles


def test_the_cascade_applies_m_equals_j_u_minus_f_for_every_controller() -> None:
    """Issue 21.4: the baselines repeated the attitude hook M = J (u - f); every built-in now keeps Cascade's."""
    ctrls = kernel.compiled_controllers()
    for c in ctrls:
        assert "attitude" not in vars(c) and "position" not in vars(c), c.__name__
        assert c._moment_laws == all(law.MOMENT for law in c.LAWS[3:])
    assert {c._moment_laws for c in ctrls} == {True, False}  # both kinds of attitude law fly through it


@needs_kernel
def test_a_code_the_c_does_not_implement_is_an_error_in_flight_never_a_value(monkeypatch, rebuilt) -> None:
    """Past the refusal (implemented() made to claim the code), the default: branch of trajectory() ends the
    flight with KernelError: no reference of zeros or NaN is flown."""
    code = max(c.KERNEL_ID for c in kernel.trajectory_kinds()) + 1
    monkeypatch.setattr(Lemniscate, "KERNEL_ID", code)
    monkeypatch.setattr(trajectories, "Lemniscate", Lemniscate, raising=False)
    rebuilt()
    real = kernel.implemented()
    monkeypatch.setattr(kernel, "implemented", lambda: {**real, "trajectory": real["trajectory"] | {code}})
    s = sim.setup(scenario.load(FAULT, ["duration=1"]))
    s.trajectory = Lemniscate()
    with pytest.raises(kernel.KernelError, match="does not implement"):
        sim.simulate(s, loop="compiled")


def test_a_broken_plugin_is_named_when_a_scenario_asks_for_its_kind(tmp_path) -> None:
    """The scenario file's `controller.kind` / `trajectory.kind` of a plug-in that failed to load: one line that
    says why, not 'unknown value' alone; a broken trajectory plug-in adds no line to other messages either."""
    site = _installed(tmp_path, "broken = my_ctl:ENTRY", {"my_ctl/__init__.py": "import no_such_module_here\n"})
    info = next(site.glob("*.dist-info"))
    (info / "entry_points.txt").write_text("[qsmc.controllers]\nbroken = my_ctl:ENTRY\n\n"
                                           "[qsmc.trajectories]\nwobble = my_ctl:KIND\n")
    for key, name in (("controller", "broken"), ("trajectory", "wobble")):
        f = tmp_path / f"{key}.yaml"
        f.write_text(f"{key}:\n  kind: {name}\n")
        r = _qsmc(site, "run", str(f), "--no-rrd", cwd=tmp_path)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1, r.stderr
        assert f":2:9: {key}.kind: unknown value '{name}'" in lines[0] and "failed to load: ModuleNotFoundError" \
            in lines[0] and "'my-ctl'" in lines[0], lines[0]
    f = tmp_path / "bad.yaml"
    f.write_text("duration: -1\n")
    r = _qsmc(site, "run", str(f), "--no-rrd", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "plug-in" not in r.stderr, r.stderr
