"""Time profiles f(t): structured YAML terms, never code.

A number (constant), or a mapping with exactly one of ``constant``, ``sine``, ``window``, ``sum``
(docs/scenarios.md). Faults, disturbances and noise are built from them.
"""

from __future__ import annotations

import math


class Profile:
    """f(t) built from structured terms; evaluation is plain float arithmetic.

    Each term declares what the compiled loop needs (qsmc/kernel.py, docs/loop.md): `KERNEL_ID`, its op code
    (PROFILE_<NAME> in qsmc/_kernel_layout.h), and `KERNEL_PARAMS`, its fields in the order of its program
    (<NAME>_P_<field>): a number is one double, a term is its program after its length, a tuple of terms their
    count and then their programs.
    """

    __slots__ = ()

    def __call__(self, t: float) -> float:  # pragma: no cover - interface
        raise NotImplementedError


class Constant(Profile):
    KERNEL_ID = 0
    KERNEL_PARAMS = ("value",)
    __slots__ = KERNEL_PARAMS

    def __init__(self, value: float) -> None:
        self.value = float(value)

    def __call__(self, t: float) -> float:
        return self.value


class Sine(Profile):
    """amplitude * sin(omega * t + phase) + offset; omega in rad/s."""

    KERNEL_ID = 1
    KERNEL_PARAMS = ("amplitude", "omega", "phase", "offset")
    __slots__ = KERNEL_PARAMS

    def __init__(self, amplitude: float, omega: float, phase: float = 0.0, offset: float = 0.0) -> None:
        self.amplitude, self.omega, self.phase, self.offset = float(amplitude), float(omega), float(phase), float(offset)

    def __call__(self, t: float) -> float:
        return self.amplitude * math.sin(self.omega * t + self.phase) + self.offset


class Window(Profile):
    """``value(t)`` for start <= t < end, else 0 (a step when end is infinite)."""

    KERNEL_ID = 2
    KERNEL_PARAMS = ("start", "end", "value")
    __slots__ = KERNEL_PARAMS

    def __init__(self, start: float, end: float, value: Profile) -> None:
        self.start, self.end, self.value = float(start), float(end), value

    def __call__(self, t: float) -> float:
        return self.value(t) if self.start <= t < self.end else 0.0


class Sum(Profile):
    KERNEL_ID = 3
    KERNEL_PARAMS = ("terms",)
    __slots__ = KERNEL_PARAMS

    def __init__(self, terms: list[Profile]) -> None:
        self.terms = tuple(terms)

    def __call__(self, t: float) -> float:
        total = 0.0
        for f in self.terms:
            total += f(t)
        return total


def profile_from_config(cfg: object) -> Profile:
    """Build a Profile from a validated profile term (see scenario schema)."""
    if isinstance(cfg, (int, float)):
        return Constant(cfg)
    assert hasattr(cfg, "items") and len(cfg) == 1, cfg  # a dict, or a qsmc.config profile section
    (kind, arg), = cfg.items()
    if kind == "constant":
        return Constant(arg)
    if kind == "sine":
        omega = arg["omega"] if arg.get("omega") is not None else 2.0 * math.pi * arg["frequency_hz"]
        return Sine(arg["amplitude"], omega, arg.get("phase", 0.0), arg.get("offset", 0.0))
    if kind == "window":
        return Window(arg["start"], arg.get("end", math.inf), profile_from_config(arg["value"]))
    if kind == "sum":
        return Sum([profile_from_config(c) for c in arg])
    raise ValueError(f"unknown profile term {kind!r}")


def _is_zero(p: Profile) -> bool:
    return isinstance(p, Constant) and p.value == 0.0
