"""Issue 21.4: the commands' modules have one concern each (compare: flying / tables / figures; report: cases and
claims / the document / flying and writing; tune: training set and objective / study / output and provenance;
cli: parsing / the bodies), at most about 550 lines, imports that flow one way, and every name other modules,
scripts and tests imported before the split still importable from where it was."""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# each command's modules, from the top (the one others import; it re-exports the rest's names) down: a module
# imports only modules after it
GROUPS = {
    "compare": ("compare", "compare_tables", "compare_figures"),
    "report": ("report", "report_text", "report_claims"),
    "tune": ("tune", "tune_output", "tune_training"),
    "cli": ("cli", "commands"),
}
MAX_LINES = 550
# names imported from these modules elsewhere in the repository before the split (grep of qsmc/, tests/, scripts/,
# benchmarks/, examples/)
NAMES = {
    "compare": ("COLUMNS", "EXTRA", "COLOURS", "Comparison", "Flight", "run", "fly", "fly_many", "check", "table_row",
                "table_csv", "table_markdown", "table_text", "write_tables", "write_rrd", "write_figures",
                "default_jobs", "_windowed", "_kinds", "_is_comparison", "_headers", "_draw", "_Chart", "_coinciding"),
    "report": ("Claim", "CASES", "PAPER", "MIN_SEEDS", "SEED_PERTURB", "SENSITIVITY", "ROOT", "TUNED", "OverSeeds",
               "Variant", "verdict", "seeds_verdict", "command", "summary_table", "readme_with", "README_BEGIN",
               "README_END", "build", "cmd_report", "main", "_case0", "_case1", "_case2", "_case3", "claims_of"),
    "tune": ("load_training", "training_files", "tune", "flight_cost", "Runner", "search_space", "defaults_value",
             "write_outputs", "TuneError", "Result", "main_tune", "gains_yaml", "loses_text", "with_gains", "nest",
             "Training", "sampler_for", "OBJECTIVE_VERSION"),
    "cli": ("main", "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT", "EXIT_OUTPUT", "EXIT_INTERRUPTED", "EXIT_NO_ASSERTIONS"),
}


def _runtime_imports(path: Path) -> set[str]:
    """The qsmc modules `path` imports anywhere (lazy imports too), leaving out ``if TYPE_CHECKING:`` blocks
    (annotations only: no import happens)."""
    out: set[str] = set()

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for n in node.orelse:
                visit(n)
            return
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            out.update(f"qsmc.{node.module}" if node.module else f"qsmc.{a.name}" for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("qsmc"):
            out.add(node.module)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(ast.parse(path.read_text(encoding="utf-8")))
    return out


@pytest.mark.parametrize("group", GROUPS)
def test_each_command_module_is_short_and_its_parts_do_not_import_it_back(group: str) -> None:
    mods = GROUPS[group]
    for i, mod in enumerate(mods):
        n = len((ROOT / "qsmc" / f"{mod}.py").read_text(encoding="utf-8").splitlines())
        assert n <= MAX_LINES, f"qsmc/{mod}.py has {n} lines"
        up = _runtime_imports(ROOT / "qsmc" / f"{mod}.py") & {f"qsmc.{m}" for m in mods[: i + 1]} - {f"qsmc.{mod}"}
        assert not up, f"qsmc/{mod}.py imports {sorted(up)}, which re-export it"


@pytest.mark.parametrize("group", GROUPS)
def test_the_names_imported_before_the_split_are_still_there(group: str) -> None:
    module = importlib.import_module(f"qsmc.{group}")
    missing = [n for n in NAMES[group] if not hasattr(module, n)]
    assert not missing, missing
