"""Planar curves, smoothing splines and constant-speed timing for the reference paths.

A reference path is a planar curve c(tau) (any regular parametrization) driven at a
constant speed v along its arc length. This module holds the pieces both reference
modules share:

- `smoothstep(u, nu)`: the degree-7 step S(u) = 35u^4 - 84u^5 + 70u^6 - 20u^7, whose
  first three derivatives vanish at u = 0 and u = 1 (a C3 blend).
- `PiecewisePoly`: piecewise polynomials (ascending powers of x - x_i) with derivatives,
  vectorized, built from a scipy spline or from quintic Hermite data.
- `waypoint_curve`: points [x, y] smoothed into a cubic (C2, natural end conditions) or
  quintic (C4, c'' = c''' = 0 at both ends) interpolating spline over the cumulative chord
  length, continued by straight tangent lines beyond the first and last points.
- `ConstantSpeedTiming` / `CurveMotion`: the time map tau(t) that runs the curve at speed v.
  The arc length s(tau_k) is integrated by Gauss-Legendre quadrature at nodes uniform in
  tau; tau(s) is the quintic Hermite interpolant of (tau_k, dtau/ds = 1/|c'|,
  d2tau/ds2 = -(c'.c'')/|c'|^4) at those nodes. The motion r(t) = c(tau(v t)) and its time
  derivatives are exact derivatives of that interpolant, so a reference built on them is
  exactly consistent with its own feedforward; the speed |r'(t)| equals v to the
  interpolation error (measured: at most 1.3e-8 relative, on the unicycle's eight).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.interpolate import make_interp_spline

from unimoto.models.base import FloatArray, wrap_angle

# Degree-7 smoothstep S(u) and its derivatives, ascending coefficients.
_S7 = np.array([0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0])
_S7_DERIVS = [np.polynomial.polynomial.polyder(_S7, k) if k else _S7 for k in range(5)]

# Gauss-Legendre nodes and weights on [0, 1] for the arc-length quadrature.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W


def smoothstep(u: FloatArray | float, nu: int = 0) -> FloatArray:
    """nu-th derivative of the degree-7 smoothstep, S clamped to 0 / 1 outside [0, 1]."""
    u = np.asarray(u, dtype=np.float64)
    inside = np.polynomial.polynomial.polyval(np.clip(u, 0.0, 1.0), _S7_DERIVS[nu])
    if nu == 0:
        return np.asarray(np.where(u <= 0.0, 0.0, np.where(u >= 1.0, 1.0, inside)))
    return np.asarray(np.where((u <= 0.0) | (u >= 1.0), 0.0, inside))


@dataclass(frozen=True)
class PiecewisePoly:
    """p(x) = sum_j coef[i, j] (x - breaks[i])^j on [breaks[i], breaks[i+1]].

    breaks: (K+1,) increasing; coef: (K, d+1, *dims). Outside [breaks[0], breaks[-1]] the
    first / last piece is extrapolated (callers handle their own extensions).
    """

    breaks: FloatArray
    coef: FloatArray

    @property
    def degree(self) -> int:
        return int(self.coef.shape[1]) - 1

    def locate(self, x: FloatArray) -> np.ndarray:
        """Index i of the piece that holds each x (clipped to the valid range)."""
        i = np.searchsorted(self.breaks, x, side="right") - 1
        return np.clip(i, 0, len(self.breaks) - 2)

    def evaluate(self, x: FloatArray, nu_max: int) -> FloatArray:
        """Derivatives 0..nu_max at x (N,): array (nu_max+1, N, *dims)."""
        x = np.asarray(x, dtype=np.float64)
        i = self.locate(x)
        dx = (x - self.breaks[i]).reshape((-1,) + (1,) * (self.coef.ndim - 2))
        c = self.coef[i]  # (N, d+1, *dims)
        d = self.degree
        out = np.empty((nu_max + 1,) + c[:, 0].shape)
        for nu in range(nu_max + 1):
            acc = np.zeros_like(c[:, 0])
            for j in range(d, nu - 1, -1):  # Horner on the nu-th derivative
                acc = acc * dx + c[:, j] * (math.factorial(j) // math.factorial(j - nu))
            out[nu] = acc
        return out


def quintic_hermite(x: FloatArray, f: FloatArray, df: FloatArray, ddf: FloatArray) -> PiecewisePoly:
    """C2 quintic interpolant with given values, first and second derivatives at nodes x (K+1,)."""
    x = np.asarray(x, dtype=np.float64)
    H = np.diff(x)
    f0, f1 = f[:-1], f[1:]
    d0, d1 = df[:-1] * H, df[1:] * H  # derivatives in the local variable w = (x - x_i) / H
    e0, e1 = ddf[:-1] * H**2, ddf[1:] * H**2
    a0, a1, a2 = f0, d0, 0.5 * e0
    # p(1) = f1, p'(1) = d1, p''(1) = e1 fix a3, a4, a5.
    M = np.array([[1.0, 1.0, 1.0], [3.0, 4.0, 5.0], [6.0, 12.0, 20.0]])
    rhs = np.stack([f1 - a0 - a1 - a2, d1 - a1 - 2.0 * a2, e1 - 2.0 * a2], axis=0)
    a345 = np.linalg.solve(M, rhs)
    a = np.stack([a0, a1, a2, a345[0], a345[1], a345[2]], axis=1)  # (K, 6) in w
    coef = a / H[:, None] ** np.arange(6)[None, :]  # in (x - x_i)
    return PiecewisePoly(breaks=x, coef=coef)


class PlanarCurve(Protocol):
    """A regular planar curve c(tau) on [tau_start, tau_end] (one period if periodic).

    derivs(tau (N,)) -> (4, N, 2): c, c', c'', c''' with respect to tau.
    breaks: parameters in [tau_start, tau_end] where the curve is less smooth (spline
    knots, blend ends), where the timing table puts nodes; () if it is smooth.
    """

    @property
    def tau_start(self) -> float: ...

    @property
    def tau_end(self) -> float: ...

    @property
    def periodic(self) -> bool: ...

    @property
    def breaks(self) -> tuple[float, ...]: ...

    def derivs(self, tau: FloatArray) -> FloatArray: ...


@dataclass(frozen=True)
class SplineCurve:
    """An interpolating spline through points, continued by its end tangents (see module doc)."""

    poly: PiecewisePoly
    tau_start: float
    tau_end: float
    periodic: bool = False

    @property
    def breaks(self) -> tuple[float, ...]:
        return tuple(float(b) for b in self.poly.breaks)

    def derivs(self, tau: FloatArray) -> FloatArray:
        tau = np.asarray(tau, dtype=np.float64)
        t = np.clip(tau, self.tau_start, self.tau_end)
        out = self.poly.evaluate(t, 3)
        beyond = (tau - t)[:, None]  # nonzero only outside the spline: straight extension
        out[0] = out[0] + beyond * out[1]
        out[2:] = np.where(beyond[None] != 0.0, 0.0, out[2:])
        return out


def waypoint_curve(waypoints: Sequence[Sequence[float]], *, degree: int = 3) -> SplineCurve:
    """Smooth [x, y] waypoints into an interpolating spline over the cumulative chord length.

    degree 3: natural cubic (C2, c'' = 0 at both ends). degree 5: quintic (C4) with
    c'' = c''' = 0 at both ends, so curvature and its derivative vanish where the straight
    extensions begin. Raises ValueError for fewer than 2 points, points that are not [x, y]
    pairs of finite numbers, repeated consecutive points, or a spline that stops (a cusp).
    """
    try:
        pts = np.array(waypoints, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"waypoints must be a list of [x, y] pairs: {exc}") from exc
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"waypoints must be a list of [x, y] pairs, got shape {pts.shape}")
    if len(pts) < 2:
        raise ValueError(f"waypoints needs at least 2 points, got {len(pts)}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("waypoints must be finite numbers")
    chord = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    for i, c in enumerate(chord):
        if c <= 1e-9 * max(1.0, float(np.max(np.abs(pts)))):
            raise ValueError(
                f"waypoints[{i + 1}] {pts[i + 1].tolist()} repeats waypoints[{i}] {pts[i].tolist()}"
            )
    tau = np.concatenate([[0.0], np.cumsum(chord)])
    if degree == 3:
        bc: object = "natural"
    elif degree == 5:
        bc = ([(2, [0.0, 0.0]), (3, [0.0, 0.0])], [(2, [0.0, 0.0]), (3, [0.0, 0.0])])
    else:
        raise ValueError(f"degree must be 3 or 5, got {degree}")
    bs = make_interp_spline(tau, pts, k=degree, bc_type=bc)
    # Taylor coefficients at the left end of each piece give the piecewise polynomial.
    coef = np.stack(
        [bs(tau[:-1], nu=j) / math.factorial(j) for j in range(degree + 1)], axis=1
    )  # (K, d+1, 2)
    curve = SplineCurve(PiecewisePoly(tau, coef), tau_start=0.0, tau_end=float(tau[-1]))
    dense = np.linspace(0.0, tau[-1], 64 * len(tau))
    speed = np.linalg.norm(curve.derivs(dense)[1], axis=1)
    if np.min(speed) < 1e-3:
        k = int(np.argmin(speed))
        near = int(np.argmin(np.abs(tau - dense[k])))
        raise ValueError(
            f"waypoints make the smoothed curve stop (a cusp near waypoints[{near}] "
            f"{pts[near].tolist()}); spread the points or avoid turning back"
        )
    return curve


@dataclass(frozen=True)
class ConstantSpeedTiming:
    """tau(s), the curve parameter as a function of arc length s [m] (see module doc).

    nodes_s: (K+1,) arc length at the nodes; tau_of_s: quintic Hermite tau(s);
    heading: (K+1,) unwrapped tangent angle at the nodes [rad]; length: arc length of the
    table [m] (one period if periodic); tau_period: parameter period; turns: tangent
    winding per period [rad]; slope_start / slope_end: dtau/ds beyond the table (open curves);
    break_s: arc length at the curve's interior breaks [m].
    """

    tau_of_s: PiecewisePoly
    heading: FloatArray
    length: float
    periodic: bool
    tau_period: float
    turns: float
    slope_start: float
    slope_end: float
    tau_start: float
    tau_end: float
    break_s: tuple[float, ...] = ()


def constant_speed_timing(curve: PlanarCurve, *, spacing: float = 0.05) -> ConstantSpeedTiming:
    """Build tau(s) with nodes about `spacing` metres of arc apart (at least 256), uniform in
    tau between the curve's breaks (which are nodes)."""
    t0, t1 = curve.tau_start, curve.tau_end
    edges = np.unique(np.clip(np.array([t0, *curve.breaks, t1], dtype=np.float64), t0, t1))
    pieces = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        coarse = np.linspace(a, b, 65)
        piece_len = float(np.sum(np.linalg.norm(np.diff(curve.derivs(coarse)[0], axis=0), axis=1)))
        k = max(256 * (b - a) / (t1 - t0), piece_len / spacing, 4.0)
        pieces.append(np.linspace(a, b, int(math.ceil(k)) + 1)[:-1])
    tau = np.concatenate([*pieces, [t1]])
    h = np.diff(tau)
    q = tau[:-1, None] + h[:, None] * _GL_X[None, :]  # (K, 8) quadrature points
    sp = np.linalg.norm(curve.derivs(q.ravel())[1], axis=1).reshape(q.shape)
    s = np.concatenate([[0.0], np.cumsum(h * (sp @ _GL_W))])
    d = curve.derivs(tau)
    c1, c2 = d[1], d[2]
    n1 = np.linalg.norm(c1, axis=1)
    if np.min(n1) <= 0.0:
        raise ValueError("the curve stops (|dc/dtau| = 0)")
    dtau = 1.0 / n1  # dtau/ds
    ddtau = -np.einsum("ij,ij->i", c1, c2) / n1**4  # d2tau/ds2
    heading = np.unwrap(np.arctan2(c1[:, 1], c1[:, 0]))
    break_s = tuple(float(s[np.argmin(np.abs(tau - b))]) for b in edges[1:-1])
    return ConstantSpeedTiming(
        tau_of_s=quintic_hermite(s, tau, dtau, ddtau),
        heading=heading,
        length=float(s[-1]),
        periodic=curve.periodic,
        tau_period=t1 - t0,
        turns=float(heading[-1] - heading[0]),
        slope_start=float(dtau[0]),
        slope_end=float(dtau[-1]),
        tau_start=t0,
        tau_end=t1,
        break_s=break_s,
    )


@dataclass(frozen=True)
class CurveMotion:
    """The curve driven at constant speed v [m/s] from its start at t = 0.

    `at(t (N,))` returns (r (4, N, 2), heading (N,)): position and its first three time
    derivatives, and the unwrapped tangent angle atan2(r'_y, r'_x) [rad], continuous in t.
    """

    curve: PlanarCurve
    timing: ConstantSpeedTiming
    speed: float

    def at(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        tm = self.timing
        s = self.speed * np.asarray(t, dtype=np.float64)
        if tm.periodic:
            m = np.floor(s / tm.length)
            s_in = s - m * tm.length
            g = tm.tau_of_s.evaluate(s_in, 3)
            g[0] = g[0] + m * tm.tau_period
            anchor = tm.heading[tm.tau_of_s.locate(s_in)] + m * tm.turns
        else:
            s_in = np.clip(s, 0.0, tm.length)
            g = tm.tau_of_s.evaluate(s_in, 3)
            below, above = s < 0.0, s > tm.length
            g[0] = np.where(below, tm.tau_start + s * tm.slope_start, g[0])
            g[0] = np.where(above, tm.tau_end + (s - tm.length) * tm.slope_end, g[0])
            g[1] = np.where(below, tm.slope_start, np.where(above, tm.slope_end, g[1]))
            g[2:] = np.where((below | above)[None], 0.0, g[2:])
            anchor = tm.heading[tm.tau_of_s.locate(s_in)]
        # Time derivatives of tau(t) = tau(s = v t): tau^(n)_t = v^n tau^(n)_s.
        v = self.speed
        t1, t2, t3 = v * g[1], v**2 * g[2], v**3 * g[3]
        c = self.curve.derivs(g[0])
        a, b, e = t1[:, None], t2[:, None], t3[:, None]
        r = np.empty_like(c)
        r[0] = c[0]
        r[1] = c[1] * a  # r' = c' tau'
        r[2] = c[2] * a**2 + c[1] * b  # r'' = c'' tau'^2 + c' tau''
        r[3] = c[3] * a**3 + 3.0 * c[2] * a * b + c[1] * e  # Faa di Bruno, third order
        heading = anchor + wrap_angle(np.arctan2(r[1, :, 1], r[1, :, 0]) - anchor)
        return r, heading


def curve_motion(curve: PlanarCurve, *, speed: float, spacing: float = 0.05) -> CurveMotion:
    """Drive `curve` at `speed` [m/s] (> 0) along its arc length."""
    if not speed > 0.0:
        raise ValueError(f"speed must be > 0, got {speed}")
    return CurveMotion(curve, constant_speed_timing(curve, spacing=spacing), float(speed))
