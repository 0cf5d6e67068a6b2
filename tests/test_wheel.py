"""Issue 25: an installed wheel (not editable, run from another directory) finds what qsmc ships: the MJCF, the
default scenarios (the environments', ``qsmc run hexagon_fault`` by name, the report's cases), the presets' tuned
gains, the trained policy and the sweep files (``qsmc sweep loe_envelope_policy`` by name, its policy by name);
qsmc/resources.py resolves each from the package, where setup.py copied them from the repository's top-level
folders (the one copy in git)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

from qsmc import resources

ROOT = Path(__file__).resolve().parent.parent

CHECKS = r"""
import json, sys
import gymnasium
import qsmc, qsmc.envs
from qsmc import airframes, report, resources, scenario, sweep, tune
env = gymnasium.make("qsmc/Hover-v0")
obs, _ = env.reset(seed=1)
cf = scenario.loads("vehicle: {preset: crazyflie2}\nduration: 1\n", "p.yaml")
training = tune.load_training(resources.TUNED / "train.yaml")
sw = sweep.load(resources.sweep_path("loe_envelope_policy"))  # a shipped sweep by name; its policy by name too
policy_flights = [f for f in sw.flights() if f.controller == "policy"][:1]
sw.resolve(policy_flights)
print(json.dumps({
    "qsmc": qsmc.__file__, "checkout": str(resources.CHECKOUT), "env": str(env.unwrapped.scenario.path),
    "obs": len(obs), "crazyflie2": cf.cfg["controller"]["gains_file"], "train": len(training.flights),
    "cases": all((report.ROOT / c.scenario).is_file() for c in report.CASES),
    "docs": str(report.default_docs()), "policy": str(resources.POLICIES / "hover_loe_ppo.onnx"),
    "sweep": str(sw.path), "sweep_base": str(sw.base_path.resolve()),
    "sweep_policy": policy_flights[0].spec.scenario.cfg.compare.gains["policy"].path,
}))
"""


def test_the_sdist_carries_every_shipped_folder() -> None:
    grafted = {line.split()[1] for line in (ROOT / "MANIFEST.in").read_text().splitlines() if line.startswith("graft ")}
    assert grafted == set(resources.SHIPPED)


@pytest.mark.slow
def test_a_wheel_installed_elsewhere_finds_the_shipped_files(tmp_path: Path) -> None:
    src = tmp_path / "src"  # a copy of the source: the in-tree build's build/ never lands in the repository
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".git", ".venv*", ".ci-venv*", "build", "runs", "*.egg-info",
                                                             "__pycache__", ".pytest_cache", ".hypothesis", "*.so"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True, timeout=600)
    wheel, = (tmp_path / "dist").glob("qsmc-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for folder, suffixes in resources.SHIPPED.items():  # every shipped file, and only those, in the same layout
        want = {f"qsmc/{p.relative_to(ROOT).as_posix()}" for p in (ROOT / folder).rglob("*")
                if p.is_file() and p.name.endswith(suffixes)}
        got = {n for n in names if n.startswith(f"qsmc/{folder}/")}
        assert want and got == want, (folder, sorted(want ^ got))
    venv = tmp_path / "venv"  # a fresh venv with qsmc from the wheel; its dependencies from the test venv
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    py = venv / "bin" / "python"
    site = Path(subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               check=True, capture_output=True, text=True).stdout.strip())
    (site / "test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")  # a path only: its .pth files,
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index", "-q",
                    str(wheel)], check=True, capture_output=True, timeout=300)  # the editable qsmc's, are not run
    here = tmp_path / "elsewhere"
    here.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    r = subprocess.run([py, "-c", CHECKS], capture_output=True, text=True, cwd=here, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    pkg = Path(got["qsmc"]).parent
    assert pkg.is_relative_to(site) and got["checkout"] == "None", got  # the wheel's qsmc, not the checkout's
    assert Path(got["env"]) == pkg / "scenarios" / "hover_loe.yaml" and got["obs"] == 18, got
    assert got["crazyflie2"] == str(pkg / "tuned" / "crazyflie2" / "proposed.yaml"), got
    assert got["train"] > 0 and got["cases"], got
    assert got["docs"] == str(Path("runs") / "report"), got  # the report never writes into the package
    qsmc = venv / "bin" / "qsmc"
    r = subprocess.run([qsmc, "run", "hexagon_fault", "--no-rrd", "-q", "--set", "duration=0.5"],
                       capture_output=True, text=True, cwd=here, env=env, timeout=300)
    assert r.returncode == 1 and "hexagon_fault: proposed, 0.50 s flown" in r.stdout, r.stdout + r.stderr
    assert "compiled loop" in r.stdout, r.stdout  # the wheel's compiled loop loads
    r = subprocess.run([qsmc, "run", "hover_loe", "--controller", "policy", "--no-rrd", "-q", "--set", "duration=0.5",
                        "--set", "compare.gains.policy.path=hover_loe_ppo"],  # the shipped policy, by name
                       capture_output=True, text=True, cwd=here, env=env, timeout=300)
    assert r.returncode in (0, 1, 5) and "hover_loe: policy, 0.50 s flown" in r.stdout, r.stdout + r.stderr
    assert Path(got["policy"]).is_file() and Path(got["policy"]).is_relative_to(pkg), got
    assert Path(got["sweep"]) == pkg / "sweeps" / "loe_envelope_policy.yaml", got  # the sweeps ship beside scenarios/
    assert Path(got["sweep_base"]) == pkg / "scenarios" / "hover_loe.yaml" and got["sweep_policy"] == got["policy"], got
    r = subprocess.run([qsmc, "sweep", "loe_envelope_policy", "--dry-run"], capture_output=True, text=True, cwd=here,
                       env=env, timeout=300)  # by name, as qsmc run takes a scenario
    assert r.returncode == 0 and "loe_envelope_policy: 216 flights" in r.stdout, r.stdout + r.stderr
    assert not any(here.iterdir())  # nothing written but where asked
