"""Where qsmc's shipped files are: the MJCF models, the scenarios, the tuned gains, the trained policy, the sweeps.

In a checkout (or an editable install) they are the repository's top-level folders, ``models/``,
``scenarios/``, ``tuned/``, ``policies/`` and ``sweeps/``: the one source of truth, in git once. A wheel carries a
copy of each inside the package (``qsmc/models/``, ``qsmc/scenarios/``, ...; setup.py's build_py copies the files
`SHIPPED` names when the wheel is built), in the same layout, so that a path relative to one of them (a
training file's ``../scenarios/...``) resolves alike in both. `ROOT` is the folder holding them;
`CHECKOUT` is the repository when qsmc runs from one (the report writes its docs/ there), else None.

    python -m qsmc.resources          # prints where they are
    qsmc run hexagon_fault            # a shipped scenario by name, from any directory
    qsmc sweep loe_envelope_policy    # a shipped sweep by name, the same way
    --set compare.gains.policy.path=hover_loe_ppo    # the shipped policy by name (when no such file is here)

This module imports nothing from qsmc (a leaf): plant, airframes, envs, report and cli read it, and
setup.py reads `SHIPPED` without importing qsmc.
"""

from __future__ import annotations

from pathlib import Path

# folder -> the suffixes of its files that a wheel carries (recursively): the MJCF, scenarios, tuned gains and
# their study summaries (the report quotes them), the trained policy, the sweep files (their ``scenario:`` and
# files are relative to themselves: ``../scenarios/...`` resolves alike in a checkout and a wheel)
SHIPPED = {"models": (".xml",), "scenarios": (".yaml",), "tuned": (".yaml", ".json"), "policies": (".onnx",),
           "sweeps": (".yaml",)}

PACKAGE = Path(__file__).resolve().parent
_WHEEL = (PACKAGE / "scenarios").is_dir()  # an installed wheel: setup.py put the copies into the package
ROOT = PACKAGE if _WHEEL else PACKAGE.parent
CHECKOUT: Path | None = None if _WHEEL else PACKAGE.parent
MODELS = ROOT / "models"  # scene.xml (what qsmc flies) includes quadrotor.xml
SCENARIOS = ROOT / "scenarios"
TUNED = ROOT / "tuned"  # the equal-budget gains (tuned/*.yaml) and each preset's (tuned/<preset>/)
POLICIES = ROOT / "policies"  # the trained policy of docs/learning.md, hover_loe_ppo.onnx
SWEEPS = ROOT / "sweeps"  # the sweep files of docs/sweeps.md and docs/learning.md


def _by_name(arg: str, folder: Path) -> str:
    """`arg` if it names a file, or is not a bare name (no folder, no suffix); else the shipped ``folder/<arg>.yaml``
    if there is one; else `arg` unchanged (the loader then says "no such file")."""
    p = Path(arg)
    if p.exists() or p.name != arg or p.suffix:
        return arg
    shipped = folder / f"{arg}.yaml"
    return str(shipped) if shipped.is_file() else arg


def scenario_path(arg: str) -> str:
    """A scenario argument of the commands: the file it names, or, when no such file exists and it is a bare name
    (no folder, no suffix), the shipped scenario of that name (``qsmc run hexagon_fault`` from any directory);
    else `arg` unchanged (the loader then says "no such file")."""
    return _by_name(arg, SCENARIOS)


def sweep_path(arg: str) -> str:
    """``qsmc sweep``'s argument by the same rule: a file, else the shipped sweep of a bare name
    (``qsmc sweep loe_envelope_policy`` from any directory)."""
    return _by_name(arg, SWEEPS)


def shipped_policy(ref: str) -> str | None:
    """The shipped policy a bare name (no folder, no suffix) names, ``hover_loe_ppo`` for
    policies/hover_loe_ppo.onnx, or None."""
    p = Path(ref)
    if p.name != ref or p.suffix:
        return None
    shipped = POLICIES / f"{ref}.onnx"
    return str(shipped) if shipped.is_file() else None


def shipped(kind: str, ref: str) -> str | None:
    """The shipped file of `kind` that a bare name names, or None: what a scenario key whose field says
    ``shipped: "policy"`` may name (`scenario.loading`)."""
    return {"policy": shipped_policy}[kind](ref)


def shipped_scenarios() -> list[str]:
    """The names of the shipped scenarios (`scenario_path` takes each)."""
    return sorted(p.stem for p in SCENARIOS.glob("*.yaml"))


def shipped_sweeps() -> list[str]:
    """The names of the shipped sweep files (`sweep_path` takes each)."""
    return sorted(p.stem for p in SWEEPS.glob("*.yaml"))


if __name__ == "__main__":
    print(f"qsmc's shipped files ({'a checkout' if CHECKOUT else 'an installed wheel'}):")
    for name, where in (("models", MODELS), ("scenarios", SCENARIOS), ("tuned", TUNED), ("policies", POLICIES),
                        ("sweeps", SWEEPS)):
        print(f"  {name + ':':<11} {where}")
    print(f"  scenarios by name: {', '.join(shipped_scenarios())}")
    print(f"  policies by name: {', '.join(sorted(p.stem for p in POLICIES.glob('*.onnx')))}")
    print(f"  sweeps by name: {', '.join(shipped_sweeps())}")
