"""The math the sliding-mode laws share: sig(x)^a and the boundary-layer sat()."""

from __future__ import annotations

import math


def sig(x: float, a: float) -> float:
    """sig(x)^a = |x|^a sgn(x)."""
    return math.copysign(abs(x) ** a, x)


def sat(x: float, width: float) -> float:
    """Boundary-layer replacement of sgn(x): x/width clipped to [-1, 1] (width <= 0 gives sgn)."""
    if width <= 0.0:
        return (x > 0.0) - (x < 0.0)
    y = x / width
    return 1.0 if y > 1.0 else -1.0 if y < -1.0 else y
