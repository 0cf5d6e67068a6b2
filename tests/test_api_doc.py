"""docs/api.md runs: every ```python block, in order, in one namespace, in a scratch directory."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks() -> list[str]:
    return BLOCK.findall((ROOT / "docs" / "api.md").read_text(encoding="utf-8"))


def test_api_doc_has_the_promised_sections() -> None:
    text = (ROOT / "docs" / "api.md").read_text(encoding="utf-8")
    for heading in ("## Load a scenario", "## Fly it", "## Compare controllers", "## Sweep", "## Read the results",
                    "### From an .rrd"):
        assert heading in text
    assert len(blocks()) >= 10


@pytest.mark.slow
def test_api_doc_examples_run(tmp_path: Path, monkeypatch, capsys) -> None:
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "api_doc"}
    for i, code in enumerate(blocks()):
        try:
            # dont_inherit: a block runs as a user runs it, without this module's `from __future__ import annotations`
            exec(compile(code, f"docs/api.md block {i + 1}", "exec", dont_inherit=True), namespace)  # noqa: S102
        except Exception as e:
            raise AssertionError(f"docs/api.md block {i + 1} failed: {e!r}\n{code}") from e
    out = capsys.readouterr().out
    assert "hexagon_fault 3.0 proposed" in out and "6.0" in out
    for f in ("runs/api_hexagon.rrd", "runs/api_hexagon.parquet", "runs/api_hexagon.csv",
              "runs/api_compare/table.csv", "runs/api_compare/compare.rrd"):
        assert (tmp_path / f).is_file(), f
    assert not [p for p in (tmp_path / "runs").rglob("*partial*")]
    assert os.path.samefile(tmp_path / "scenarios", ROOT / "scenarios")
