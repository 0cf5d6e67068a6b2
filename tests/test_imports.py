"""What a command imports that it does not need costs start-up time and resident memory in every process (README,
Performance: `qsmc run --help` < 0.5 s, peak RSS of a run and of a sweep worker <= 250 MB). Each test runs a fresh
interpreter and lists the heavy modules it loaded."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("pydantic", "rerun", "pyarrow", "mujoco", "yaml")


def _loaded(code: str) -> set[str]:
    """The HEAVY top-level modules a fresh interpreter holds after running `code`."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({list(HEAVY)!r}))))")
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_run_help_lists_the_controllers_without_pydantic_rerun_or_mujoco() -> None:
    # the help lists every controller (their titles and docs): the registry loads, the scenario models do not
    code = ("import contextlib, io\nfrom qsmc import cli\nbuf = io.StringIO()\n"
            "with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):\n    cli.main(['run', '--help'])\n"
            "assert 'policy' in buf.getvalue() and 'proposed' in buf.getvalue(), buf.getvalue()")
    assert _loaded(code) == set()


def test_the_policy_option_is_still_a_scenario_key() -> None:
    # its pydantic field is built when first read (LazyOptions), with the same annotation and default
    from qsmc.controllers import registry

    options = registry.get("policy").options
    assert list(options) == ["path"] and options["path"][1].default is None


def test_a_run_writing_its_rrd_does_not_import_pandas(tmp_path) -> None:
    # pyarrow would import pandas (about 47 MB resident) at Rerun's first column; qsmc.arrow_pandas holds it back
    rrd = tmp_path / "r.rrd"
    code = ("from qsmc import sim, scenario\n"
            f"sim.run(scenario.load('scenarios/hexagon_fault.yaml', ['duration=2']), {str(rrd)!r})")
    loaded = _loaded(code)
    assert rrd.stat().st_size > 0 and "rerun" in loaded and "pyarrow" in loaded
    assert "pandas" not in {m.split(".")[0] for m in _modules(code)}


def _modules(code: str) -> list[str]:
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_pandas_imported_later_converts_as_if_pyarrow_had_found_it_at_first() -> None:
    # a Series with a None converts to a null (pandas' rules), not to NaN (a generic sequence's), after hold_back
    code = ("from qsmc import arrow_pandas\nimport numpy as np, pyarrow as pa\narrow_pandas.hold_back()\n"
            "import sys\nassert 'pandas' not in sys.modules\nimport pandas as pd\n"
            "a = pa.array(pd.Series([1.0, 2.0, None]))\nassert a.null_count == 1, a\n"
            "assert pa.Table.from_pandas(pd.DataFrame({'x': [1, 2]})).num_rows == 2")
    _modules(code)


def test_a_ray_sweep_worker_does_not_import_pyarrow() -> None:
    # Ray's serialization context imports pyarrow (about 30 MB) for reducers of pyarrow tables, which no qsmc task
    # sends; RayEngine's worker_process_setup_hook (arrow_pandas.ray_worker_setup) builds it without
    pytest = __import__("pytest")
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'qsmc[cluster]')")
    code = ("import os\nos.environ['RAY_USAGE_STATS_ENABLED'] = '0'\nimport ray\nfrom qsmc import engines, scenario\n"
            "eng = engines.RayEngine(None, 1)\n"
            "sc = scenario.load('scenarios/hexagon_fault.yaml', ['duration=0.5'])\n"
            "spec = engines.FlightSpec.of(sc, 'tsmc')\n"
            "def mods(spec):\n    import sys\n    from qsmc import engines\n    row = engines.fly(spec)\n"
            "    return row['error'], sorted({m.split('.')[0] for m in sys.modules})\n"
            "err, worker = ray.get(ray.remote(num_cpus=1)(mods).remote(spec))\neng.close()\n"
            "assert err is None, err\nprint('WORKER', ' '.join(worker))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert out.returncode == 0, out.stderr[-2000:]
    worker = set(next(line for line in out.stdout.splitlines() if line.startswith("WORKER")).split()[1:])
    assert "mujoco" in worker and "pydantic" in worker  # it flew
    assert "pyarrow" not in worker and "pandas" not in worker
