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
