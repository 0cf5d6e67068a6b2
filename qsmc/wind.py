"""Wind: a mean vector plus Dryden turbulence, acting through the drag on the air-relative velocity.

The drag of eq. 7 becomes ``F = −C_f · (v − v_wind)`` (world frame). The turbulence is the Dryden
model in the low-altitude form of MIL-F-8785C (as in MIL-HDBK-1797 and MATLAB's "Dryden Wind
Turbulence Model (Continuous)" block), frozen at one altitude h and one airspeed V for the flight:

    L_w = h,   L_u = L_v = h / (0.177 + 0.000823 h)^1.2            (h in ft, 10 ft <= h <= 1000 ft)
    σ_w = 0.1 W20,   σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4     (W20: wind speed at 20 ft)
    Φ_u(ω) = σ_u² (2 L_u / (π V)) / (1 + (L_u ω / V)²)
    Φ_v(ω) = σ_v² (L_v / (π V)) (1 + 3 (L_v ω / V)²) / (1 + (L_v ω / V)²)²     (Φ_w: L_w, σ_w)

(one-sided PSDs in rad/s: ∫₀^∞ Φ dω = σ²). u is along the mean wind's horizontal direction (world x
when there is none), v horizontal to its left, w up. Samples are drawn up front, one per physics
step, from a seeded generator, by the exact discretisation of each spectrum's shaping filter (a
first-order Gauss-Markov process for u, a second-order one for v and w), started in its stationary
distribution: the sampled sequence has exactly the Dryden autocovariance at the sample times.
Both loops only read the table.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import WindConfig

FT = 0.3048  # m
KNOT = 0.514444  # m/s
INTENSITY_W20 = {"light": 15.0 * KNOT, "moderate": 30.0 * KNOT, "severe": 45.0 * KNOT}  # MIL-F-8785C
SEED_STREAM = 7  # wind draws use np.random.default_rng((seed, SEED_STREAM, component)): apart from the noise


def dryden_params(altitude: float, w20: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """((L_u, L_v, L_w) in m, (σ_u, σ_v, σ_w) in m/s) of the low-altitude model at `altitude` m."""
    h = altitude / FT
    if not 10.0 - 1e-9 <= h <= 1000.0 + 1e-9:
        raise ValueError(f"the low-altitude Dryden model holds for 10-1000 ft (3.048-304.8 m), got {altitude:g} m")
    base = 0.177 + 0.000823 * h
    l_uv = h / base**1.2 * FT
    s_w = 0.1 * w20
    s_uv = s_w / base**0.4
    return (l_uv, l_uv, h * FT), (s_uv, s_uv, s_w)


def psd(component: int, omega: np.ndarray, length: float, sigma: float, airspeed: float) -> np.ndarray:
    """The one-sided Dryden PSD (m²/s² per rad/s) of component 0 (u), 1 (v) or 2 (w) at `omega` rad/s."""
    x = length * np.asarray(omega, dtype=float) / airspeed
    if component == 0:
        return sigma**2 * (2.0 * length / (math.pi * airspeed)) / (1.0 + x * x)
    return sigma**2 * (length / (math.pi * airspeed)) * (1.0 + 3.0 * x * x) / (1.0 + x * x) ** 2


def _first_order(n: int, phi: float, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """x_{k+1} = φ x_k + σ sqrt(1 − φ²) e_k, φ = exp(−V dt / L): exact samples of the covariance σ² exp(−V|τ|/L)."""
    x0 = sigma * rng.standard_normal()
    e = rng.standard_normal((n - 1, 1)) * (sigma * math.sqrt(1.0 - phi * phi))
    return _recursion(np.array([[phi]]), e, np.array([x0]))[:, 0]


def _second_order(n: int, a: float, dt: float, rng: np.random.Generator) -> np.ndarray:
    """States (x, ẋ) of ẍ + 2a ẋ + a² x = η (unit white noise), sampled exactly every dt, stationary start."""
    e = math.exp(-a * dt)
    phi = np.array([[e * (1.0 + a * dt), e * dt], [e * (-a * a * dt), e * (1.0 - a * dt)]])  # exp(A dt)
    # Q = ∫₀^dt exp(A s) B Bᵀ exp(A s)ᵀ ds, A = [[0, 1], [-a², -2a]], B = [0, 1]ᵀ: exp(A s) B = e^{-as} (s, 1 - a s).
    # Gauss-Legendre is exact here to rounding (the integrand is smooth on a tiny interval); P - Φ P Φᵀ would cancel
    # catastrophically. Scalar math throughout (no LAPACK, no numpy transcendental): the same bits on every machine.
    q00 = q01 = q11 = 0.0
    for node, weight in gauss_legendre(12):
        s = 0.5 * dt * (node + 1.0)
        g = math.exp(-a * s)
        g0, g1 = g * s, g * (1.0 - a * s)
        w = 0.5 * dt * weight
        q00 += g0 * g0 * w
        q01 += g0 * g1 * w
        q11 += g1 * g1 * w
    l00 = math.sqrt(q00)  # Cholesky factor of the 2x2 Q, in closed form
    l10 = q01 / l00
    l11 = math.sqrt(q11 - l10 * l10)
    x0 = np.array([math.sqrt(1.0 / (4.0 * a**3)), math.sqrt(1.0 / (4.0 * a))]) * rng.standard_normal(2)
    # P = diag(1/(4a³), 1/(4a)): the stationary covariance (A P + P Aᵀ + B Bᵀ = 0)
    z = rng.standard_normal((n - 1, 2))
    w = np.empty((n - 1, 2))
    np.multiply(z[:, 0], l00, out=w[:, 0])  # w = z Lᵀ, one multiply or add per ufunc call
    w[:, 1] = z[:, 0] * l10
    w[:, 1] += z[:, 1] * l11
    return _recursion(phi, w, x0)


@functools.cache
def gauss_legendre(n: int) -> tuple[tuple[float, float], ...]:
    """(node, weight) pairs of the n-point Gauss-Legendre rule on [-1, 1], by Newton's method on P_n in scalar
    floats (numpy's leggauss solves an eigenproblem through LAPACK, whose last bits depend on the BLAS kernel)."""
    rule = []
    for i in range(1, n + 1):
        x = math.cos(math.pi * (i - 0.25) / (n + 0.5))
        for _ in range(100):
            p0, p1 = 1.0, x
            for k in range(2, n + 1):
                p0, p1 = p1, ((2 * k - 1) * x * p1 - (k - 1) * p0) / k
            dp = n * (x * p1 - p0) / (x * x - 1.0)
            step = p1 / dp
            x -= step
            if abs(step) <= 1e-16:
                break
        p0, p1 = 1.0, x
        for k in range(2, n + 1):
            p0, p1 = p1, ((2 * k - 1) * x * p1 - (k - 1) * p0) / k
        dp = n * (x * p1 - p0) / (x * x - 1.0)
        rule.append((x, 2.0 / ((1.0 - x * x) * dp * dp)))
    return tuple(rule)


def _dot(v: list[float], row: list[float]) -> float:
    """v[0] row[0] + v[1] row[1] + ..., summed left to right in Python floats: one element of a matrix-vector product
    without BLAS (whose sums depend on its kernel and thread count) and without a fused multiply-add."""
    acc = v[0] * row[0]
    for j in range(1, len(v)):
        acc += v[j] * row[j]
    return acc


def _recursion(phi: np.ndarray, w: np.ndarray, x0: np.ndarray, block: int = 256) -> np.ndarray:
    """x_0 = x0, x_{k+1} = Φ x_k + w_k, in blocks: inside one, x_{s+i+1} = Φ^{i+1} x_s + Σ_{j<=i} Φ^{i-j} w_{s+j}.

    The sums of every block come from a doubling scan (after the pass for d, each row holds the sum over its last
    2d inputs: y_i += Φ^d y_{i-d}), all blocks at once; only the block starts x_s run in sequence. Elementwise
    ufuncs for the scan (one multiply or add per call, on component-major planes), Python floats (`_dot`, the same
    products and sums) for the powers of Φ and the block starts: no BLAS, so the table is the same on every machine
    and thread count."""
    m = len(x0)
    n = len(w) + 1
    nb = -(-(n - 1) // block)
    # Φ^0 .. Φ^block, and below the block starts, in Python floats: a few hundred tiny products, which as ufunc calls
    # on 2x2 arrays cost more than the whole scan (the same IEEE products and sums, in the same order, as the scan's)
    f = phi.tolist()
    p = [[1.0 if r == c else 0.0 for c in range(m)] for r in range(m)]
    plist = [p]
    for _ in range(block):
        p = [[_dot([f[r][j] for j in range(m)], [p[j][c] for j in range(m)]) for c in range(m)] for r in range(m)]
        plist.append(p)
    powers = np.array(plist)
    # component-major, conv[c] the (nb, block) sums of component c: each ufunc walks contiguous rows; per element,
    # acc = x_0 Φ^d[i,0], acc += x_j Φ^d[i,j] (j = 1..m-1), then conv[i] += acc: each an exact IEEE rounding
    conv = np.zeros((m, nb, block))
    for c in range(m):
        conv[c].reshape(nb * block)[: n - 1] = w[:, c]
    d = 1
    while d < block:
        pd = plist[d]
        add = []  # the right side, every component, before any sum
        for i in range(m):
            acc = conv[0, :, :-d] * pd[i][0]
            for j in range(1, m):
                acc += conv[j, :, :-d] * pd[i][j]
            add.append(acc)
        for i in range(m):
            conv[i, :, d:] += add[i]
        d *= 2
    last, pb = conv[:, :, -1].T.tolist(), plist[block]
    x = np.asarray(x0, dtype=float).tolist()
    rows = []
    for b in range(nb):
        rows.append(x)
        x = [last[b][i] + _dot(x, pb[i]) for i in range(m)]
    starts = np.array(rows)
    for i in range(m):  # states = conv + Φ^{i+1} x_s, for every row i of every block
        for j in range(m):
            conv[i] += powers[1:, i, j][None, :] * starts[:, j][:, None]
    out = np.empty((n, m))
    out[0] = x0
    for c in range(m):
        out[1:, c] = conv[c].reshape(nb * block)[: n - 1]
    return out


def turbulence(n: int, dt: float, altitude: float, w20: float, airspeed: float, seed: int) -> np.ndarray:
    """(n, 3) Dryden turbulence (u, v, w) in m/s at the physics steps, seeded."""
    (l_u, l_v, l_w), (s_u, s_v, s_w) = dryden_params(altitude, w20)
    # one generator per component, each drawing in time order: a shorter flight gets a prefix of the same wind
    rng = [np.random.default_rng((seed, SEED_STREAM, c)) for c in range(3)]
    out = np.empty((n, 3))
    out[:, 0] = _first_order(n, math.exp(-airspeed * dt / l_u), s_u, rng[0]) if n > 1 else s_u * rng[0].standard_normal(n)
    for c, (length, sigma) in ((1, (l_v, s_v)), (2, (l_w, s_w))):
        a = airspeed / length  # 1/s, the double pole of (1 + √3 T s) / (1 + T s)², T = L / V
        x = _second_order(n, a, dt, rng[c]) if n > 1 else np.zeros((n, 2))
        y = a * a * x[:, 0] + math.sqrt(3.0) * a * x[:, 1]  # numerator a²(1 + √3 s / a) = a² + √3 a s
        var = a**4 / (4.0 * a**3) + 3.0 * a * a / (4.0 * a)  # its stationary variance (P diagonal)
        out[:, c] = y * (sigma / math.sqrt(var))
    return out


class Wind:
    """The wind velocity (world frame, m/s) at each physics step: mean plus turbulence, as one table."""

    __slots__ = ("mean", "turbulent", "table")

    def __init__(self, mean: tuple[float, float, float], n_steps: int, dt: float, turbulence_cfg: dict | None,
                 seed: int) -> None:
        mean = tuple(float(v) for v in mean)
        table = np.tile(np.asarray(mean, dtype=float), (n_steps + 1, 1))
        self.turbulent = turbulence_cfg is not None
        if turbulence_cfg is not None:
            c = turbulence_cfg
            uvw = turbulence(n_steps + 1, dt, c["altitude"], c["w20"], c["airspeed"], seed)
            heading = math.atan2(mean[1], mean[0]) if math.hypot(mean[0], mean[1]) > 0.0 else 0.0
            ch, sh = math.cos(heading), math.sin(heading)
            table[:, 0] += ch * uvw[:, 0] - sh * uvw[:, 1]
            table[:, 1] += sh * uvw[:, 0] + ch * uvw[:, 1]
            table[:, 2] += uvw[:, 2]
        self.mean = mean
        self.table = np.ascontiguousarray(table)  # the Python loop reads it as lists (table.tolist()), the C as is

    @classmethod
    def from_config(cls, wind: WindConfig, n_steps: int, dt: float, seed: int) -> Wind | None:
        """The wind of a scenario's `wind` section over n_steps physics steps of `dt` s; None when it has no mean
        and no turbulence. W20 is `turbulence.w20`, else the intensity's (INTENSITY_W20); the Dryden airspeed is
        `turbulence.airspeed`, else |mean|."""
        tb = wind.turbulence
        w20 = tb.w20 if tb.w20 is not None else INTENSITY_W20.get(tb.intensity)
        turbulence = None if w20 is None else {
            "w20": w20, "altitude": tb.altitude,
            "airspeed": tb.airspeed if tb.airspeed is not None else math.sqrt(sum(c * c for c in wind.mean))}
        return cls(wind.mean, n_steps, dt, turbulence, seed) if turbulence or any(wind.mean) else None

    def __call__(self, k: int) -> tuple[float, float, float]:
        """The wind at physics step k (m/s, world frame)."""
        wx, wy, wz = self.table[k].tolist()
        return wx, wy, wz
