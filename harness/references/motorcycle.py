"""Reference paths for the riderless motorcycle (Sect. 7.4.7: lane following, lane change,
overtaking; docs/mathematics.md).

The rear contact (x, y) follows a planar path at constant speed v_d = `speed`; psi_d is
the path's tangent angle (unwrapped, continuous), sigma_d its curvature, and
delta_d = atan(p sigma_d) (sigma = tan(delta) / p). The feedforward u* of eq. 7.82 is
(v_dot_d, delta_dot_d) = (0, p sigma_dot_d / (1 + (p sigma_d)^2)).
With params.lean_steer (sigma = tan(delta) / (p cos(phi))), delta_d = atan(w),
w = p sigma_d cos(phi_d), and delta_dot_d = w_dot / (1 + w^2),
w_dot = p (sigma_dot_d cos(phi_d) - sigma_d sin(phi_d) phi_dot_d).

The lean. Row 5 of the corrected model (docs/mathematics.md) reads

    h phi_ddot = g sin(phi) + cos(phi) [ (1 + kappa + h sigma sin(phi)) sigma v^2 + b psi_ddot ],
    psi_ddot = v_dot sigma + v sigma_dot.                                      (R)

(kappa = params.kappa, the wheels' gyroscopic ratio, 0 by default; sigma, psi_ddot are the
path's, whatever the steering kinematics.)

- lean="exact" (default): phi_d(t) is the bounded solution of (R) along the path (stable
  inversion of the unstable roll mode), so x_ref(t), u_ref(t) is an exact trajectory of
  the model: f(x_ref, u_ref) = d/dt x_ref in every row (roll row: residual below 1e-10
  rad/s^2, measured in tests/test_reference_motorcycle.py). It is solved once, at construction, with
  scipy's solve_bvp; periodic paths take periodic boundary conditions, open paths the
  condition that the lean decays on the straight lines before and after the curved part
  (phi_dot = +-2 sqrt(g/h) sin(phi/2), the exact separatrix of h phi'' = g sin phi), and
  the tails are closed form there: tan(phi/4) = tan(phi_0/4) exp(+-sqrt(g/h) t). The lean
  therefore begins slightly before the curvature does (time constant sqrt(h/g) = 0.24 s).
  Construction takes 0.1-0.4 s (solve_bvp, tol 1e-11, nodes 5 ms apart and at the breaks).
- lean="quasi_static": phi_d solves (R) with phi_ddot = 0 at each t (docs/mathematics.md,
  `balance_lean`), phi_dot_d is its time derivative (central difference, 1e-4 s). Row 5
  of f then differs from d/dt phi_dot_d by phi_ddot_d (measured: up to 0.23 rad/s^2 on
  the slalom at 5 m/s, 0.09 on the overtake), and phi_dot_d jumps where a blend begins or
  ends. Its lean differs from the exact one by up to 0.011 rad (slalom).
On the circle both are the constant exact lean (not the small-angle atan(-sigma v^2/g)).

Paths (all start at (0, 0) heading +x; waypoints at the first point along its tangent).
S is the degree-7 smoothstep (C3: curvature and its derivative continuous, so
delta_dot_d is continuous and bounded):

- "lane_change": y(x) = W S((x - 20) / 40), W = size (default 3.5 m): 20 m straight, a
  3.5 m shift over 40 m, then straight on y = W for ever. duration = 80 m / speed (the
  manoeuvre plus 20 m of straight).
- "circle": radius R = size (default 20 m), counter-clockwise, centre (0, R). Periodic.
- "slalom": y(x) = A (1 - cos(2 pi x / 30)), A = size (default 1.5 m), wavelength 30 m: a
  weave between y = 0 and y = 2 A that starts at a trough (curvature A (2 pi / 30)^2 there,
  so it starts already leaning). Periodic.
- "overtake": y(x) = W [S((x - 20) / 40) - S((x - 100) / 40)], W = size (default 3.5 m):
  out over 40 m, 40 m alongside, back over 40 m, then straight on y = 0. duration =
  160 m / speed.
- "waypoints": a quintic spline (C4) through the points over the cumulative chord length,
  with c'' = c''' = 0 at both ends, continued straight along the end tangents; duration =
  arc length / speed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.integrate import solve_bvp

from unimoto.harness.references.paths import MOTORCYCLE_PATHS
from unimoto.harness.references.spline import (
    CurveMotion,
    PiecewisePoly,
    PlanarCurve,
    curve_motion,
    quintic_hermite,
    smoothstep,
    waypoint_curve,
)
from unimoto.harness.references.unicycle import CircleCurve
from unimoto.models.base import FloatArray
from unimoto.models.motorcycle import INPUT_NAMES, STATE_NAMES, MotorcycleParams

LANE_LEAD = 20.0  # straight before a lane change [m]
LANE_LENGTH = 40.0  # longitudinal length of one lane change [m]
OVERTAKE_ALONGSIDE = 40.0  # straight run in the other lane [m]
SLALOM_WAVELENGTH = 30.0  # [m]
LEAN_DT = 0.005  # node spacing of the exact lean's quintic Hermite [s]


def balance_lean(
    sigma: FloatArray | float,
    v: FloatArray | float,
    psi_ddot: FloatArray | float,
    p: MotorcycleParams,
) -> FloatArray:
    """Quasi-static lean [rad]: the root of (R) with phi_ddot = 0 (docs/mathematics.md), vectorized.

    Divided by cos(phi): H(phi) = g tan(phi) + c + k sin(phi) = 0,
    c = (1 + kappa) sigma v^2 + b psi_ddot,
    k = h sigma^2 v^2 >= 0. H' = g / cos^2(phi) + k cos(phi) > 0 on (-pi/2, pi/2): one root,
    found by Newton's method from the small-angle guess atan(-c / g).
    """
    sigma = np.asarray(sigma, dtype=np.float64)
    c = (1.0 + p.kappa) * sigma * np.asarray(v) ** 2 + p.b * np.asarray(psi_ddot)
    k = p.h * sigma**2 * np.asarray(v) ** 2
    phi = np.arctan(-c / p.g)
    lim = 0.5 * math.pi - 1e-9
    for _ in range(60):
        cp = np.cos(phi)
        step = (p.g * np.tan(phi) + c + k * np.sin(phi)) / (p.g / cp**2 + k * cp)
        phi = np.clip(phi - step, -lim, lim)
        if np.all(np.abs(step) < 1e-15):
            break
    return np.asarray(phi)


def roll_accel(
    phi: FloatArray, sigma: FloatArray, v: FloatArray, psi_ddot: FloatArray, p: MotorcycleParams
) -> FloatArray:
    """phi_ddot [rad/s^2] from (R): (1/h) {g sin phi + cos phi [(1 + kappa + h sigma sin phi)
    sigma v^2 + b psi_ddot]} (row 5 of eq. 7.71, corrected as in docs/mathematics.md)."""
    s, c = np.sin(phi), np.cos(phi)
    return np.asarray(
        (p.g * s + c * ((1.0 + p.kappa + p.h * sigma * s) * sigma * v**2 + p.b * psi_ddot)) / p.h
    )


@dataclass(frozen=True)
class LateralCurve:
    """c(x) = (x, sum_i W_i S((x - x_i) / L_i)) for x in [0, tau_end]; straight beyond."""

    shifts: tuple[tuple[float, float, float], ...]  # (x_i [m], L_i [m], W_i [m])
    tau_end: float
    tau_start: float = 0.0
    periodic: bool = False

    @property
    def breaks(self) -> tuple[float, ...]:
        return tuple(b for x0, L, _ in self.shifts for b in (x0, x0 + L))

    def derivs(self, tau: FloatArray) -> FloatArray:
        x = np.asarray(tau, dtype=np.float64)
        y = np.zeros((4, len(x)))
        for x0, L, W in self.shifts:
            u = (x - x0) / L
            for nu in range(4):
                y[nu] += W * smoothstep(u, nu) / L**nu
        out = np.zeros((4, len(x), 2))
        out[0, :, 0], out[1, :, 0] = x, 1.0
        out[:, :, 1] = y
        return out


@dataclass(frozen=True)
class SlalomCurve:
    """c(x) = (x, A (1 - cos(k x))), k = 2 pi / wavelength; one period x in [0, wavelength]."""

    amplitude: float  # A [m]
    wavelength: float  # [m]
    tau_start: float = 0.0
    periodic: bool = True
    breaks: tuple[float, ...] = ()

    @property
    def tau_end(self) -> float:
        return self.wavelength

    def derivs(self, tau: FloatArray) -> FloatArray:
        x = np.asarray(tau, dtype=np.float64)
        A, k = self.amplitude, 2.0 * math.pi / self.wavelength
        s, c = np.sin(k * x), np.cos(k * x)
        out = np.zeros((4, len(x), 2))
        out[0, :, 0], out[1, :, 0] = x, 1.0
        out[0, :, 1] = A * (1.0 - c)
        out[1, :, 1] = A * k * s
        out[2, :, 1] = A * k**2 * c
        out[3, :, 1] = -A * k**3 * s
        return out


def _turning(r: FloatArray) -> tuple[FloatArray, ...]:
    """From r (4, N, 2) (position and time derivatives): v, v_dot, sigma, sigma_dot, psi_ddot.

    psi_dot = (r' x r'') / v^2, sigma = psi_dot / v = (r' x r'') / v^3,
    sigma_dot = (r' x r''') / v^3 - 3 (r' x r'') (r'.r'') / v^5,
    psi_ddot = v_dot sigma + v sigma_dot.
    """
    r1, r2, r3 = r[1], r[2], r[3]
    v = np.hypot(r1[:, 0], r1[:, 1])
    dot12 = np.einsum("ij,ij->i", r1, r2)
    x12 = r1[:, 0] * r2[:, 1] - r1[:, 1] * r2[:, 0]
    x13 = r1[:, 0] * r3[:, 1] - r1[:, 1] * r3[:, 0]
    v_dot = dot12 / v
    sigma = x12 / v**3
    sigma_dot = x13 / v**3 - 3.0 * x12 * dot12 / v**5
    return v, v_dot, sigma, sigma_dot, v_dot * sigma + v * sigma_dot


@dataclass(frozen=True)
class LeanProfile:
    """The exact lean phi(t) [rad] (see module doc): a quintic Hermite on [0, t_end].

    periodic: repeat with period t_end; else closed-form separatrix tails outside, with
    rate a = sqrt(g/h) [1/s]. constant: phi(t) = constant (poly None), for the circle.
    """

    poly: PiecewisePoly | None
    t_end: float
    periodic: bool
    a: float
    constant: float = 0.0

    def at(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(phi (N,), phi_dot (N,)) at times t (N,)."""
        t = np.asarray(t, dtype=np.float64)
        if self.poly is None:
            return np.full(t.shape, self.constant), np.zeros(t.shape)
        if self.periodic:
            d = self.poly.evaluate(t - np.floor(t / self.t_end) * self.t_end, 1)
            return d[0], d[1]
        d = self.poly.evaluate(np.clip(t, 0.0, self.t_end), 1)
        phi, phid = d[0], d[1]
        for edge, sign, mask in ((0.0, 1.0, t < 0.0), (self.t_end, -1.0, t > self.t_end)):
            if np.any(mask):
                phi0 = float(self.poly.evaluate(np.array([edge]), 0)[0, 0])
                tail = 4.0 * np.arctan(math.tan(0.25 * phi0) * np.exp(sign * self.a * (t - edge)))
                phi = np.where(mask, tail, phi)
                phid = np.where(mask, sign * 2.0 * self.a * np.sin(0.5 * tail), phid)
        return phi, phid


def solve_lean(
    motion: CurveMotion,
    p: MotorcycleParams,
    *,
    t_end: float,
    periodic: bool,
    tol: float = 1e-11,
    mesh_dt: float = 0.005,
) -> LeanProfile:
    """The bounded solution of (R) along `motion` on [0, t_end] (see module doc)."""
    a = math.sqrt(p.g / p.h)

    def turning(t: FloatArray) -> tuple[FloatArray, ...]:
        r, _ = motion.at(t)
        v, _, sigma, _, psi_dd = _turning(r)
        return v, sigma, psi_dd

    def fun(t: FloatArray, y: FloatArray) -> FloatArray:
        v, sigma, psi_dd = turning(t)
        return np.vstack([y[1], roll_accel(y[0], sigma, v, psi_dd, p)])

    def jac(t: FloatArray, y: FloatArray) -> FloatArray:
        v, sigma, psi_dd = turning(t)
        s, c = np.sin(y[0]), np.cos(y[0])
        # d/dphi of h phi_ddot:
        # g c - s [(1 + kappa + h sigma s) sigma v^2 + b psi_dd] + c^2 h sigma^2 v^2
        k = 1.0 + p.kappa
        d = (p.g * c - s * ((k + p.h * sigma * s) * sigma * v**2 + p.b * psi_dd)) / p.h
        d = d + c**2 * sigma**2 * v**2
        J = np.zeros((2, 2, len(t)))
        J[0, 1] = 1.0
        J[1, 0] = d
        return J

    def bc(ya: FloatArray, yb: FloatArray) -> FloatArray:
        if periodic:
            return ya - yb
        # The lean decays on the straights: the separatrices of h phi'' = g sin(phi).
        return np.array(
            [ya[1] - 2.0 * a * math.sin(0.5 * ya[0]), yb[1] + 2.0 * a * math.sin(0.5 * yb[0])]
        )

    # Nodes uniform between the curve's breaks (where the lean's third derivative jumps).
    edges = np.unique(
        np.clip([0.0, *(b / motion.speed for b in motion.timing.break_s), t_end], 0.0, t_end)
    )

    def grid(dt: float) -> FloatArray:
        parts = [
            np.linspace(a0, a1, int(math.ceil((a1 - a0) / dt)) + 1)[:-1]
            for a0, a1 in zip(edges[:-1], edges[1:], strict=True)
        ]
        return np.concatenate([*parts, [t_end]])

    mesh = grid(mesh_dt)
    v, sigma, psi_dd = turning(mesh)
    guess = balance_lean(sigma, v, psi_dd, p)
    y0 = np.vstack([guess, np.gradient(guess, mesh)])
    sol = solve_bvp(fun, bc, mesh, y0, fun_jac=jac, tol=tol, max_nodes=200_000)
    if not sol.success:
        raise ValueError(f"no bounded lean along this path at this speed: {sol.message}")
    nodes = grid(LEAN_DT)
    y = sol.sol(nodes)
    if periodic:
        y[:, -1] = y[:, 0]
    v, sigma, psi_dd = turning(nodes)
    phi_dd = roll_accel(y[0], sigma, v, psi_dd, p)
    return LeanProfile(quintic_hermite(nodes, y[0], y[1], phi_dd), t_end, periodic, a)


@dataclass(frozen=True)
class MotorcycleReference:
    """x_ref = (x, y, psi, phi, phi_dot, v, delta), u_ref = (v_dot, delta_dot); see module doc.

    lean: the exact lean profile, or None for the quasi-static lean.
    """

    name: str
    motion: CurveMotion
    params: MotorcycleParams
    lean: LeanProfile | None
    duration: float | None
    state_names: tuple[str, ...] = STATE_NAMES
    input_names: tuple[str, ...] = INPUT_NAMES
    _last: list = field(default_factory=list, repr=False, compare=False)

    def _roll(self, t: FloatArray, r: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.lean is not None:
            return self.lean.at(t)
        p, h = self.params, 1e-4

        def qs(tt: FloatArray, rr: FloatArray) -> FloatArray:
            v, _, sigma, _, psi_dd = _turning(rr)
            return balance_lean(sigma, v, psi_dd, p)

        phi = qs(t, r)
        ahead, behind = self.motion.at(t + h)[0], self.motion.at(t - h)[0]
        return phi, (qs(t + h, ahead) - qs(t - h, behind)) / (2.0 * h)

    def sample(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """At times t (N,): x_ref (N, 7), u_ref (N, 2), flat (3, N, 2)."""
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        r, psi = self.motion.at(t)
        v, v_dot, sigma, sigma_dot, _ = _turning(r)
        phi, phi_dot = self._roll(t, r)
        P = self.params.p
        if self.params.lean_steer:
            # sigma = tan(delta) / (p cos(phi)): delta = atan(w), w = p sigma cos(phi).
            c, s = np.cos(phi), np.sin(phi)
            w = P * sigma * c
            delta = np.arctan(w)
            delta_dot = P * (sigma_dot * c - sigma * s * phi_dot) / (1.0 + w**2)
        else:
            delta = np.arctan(P * sigma)  # sigma = tan(delta) / p
            delta_dot = P * sigma_dot / (1.0 + (P * sigma) ** 2)
        x = np.column_stack([r[0, :, 0], r[0, :, 1], psi, phi, phi_dot, v, delta])
        return x, np.column_stack([v_dot, delta_dot]), r[:3]

    def states(self, t: FloatArray) -> FloatArray:
        return self.sample(t)[0]

    def inputs(self, t: FloatArray) -> FloatArray:
        return self.sample(t)[1]

    def flats(self, t: FloatArray) -> FloatArray:
        """(3, N, 2): position, velocity, acceleration of the rear contact at times t (N,)."""
        r, _ = self.motion.at(np.atleast_1d(np.asarray(t, dtype=np.float64)))
        return r[:3]

    def _one(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        hit = self._last
        if hit and hit[0] == t:
            return hit[1]
        x, u, f = self.sample(np.array([t], dtype=np.float64))
        val = (x[0], u[0], f[:, 0])
        hit[:] = [t, val]
        return val

    def state(self, t: float) -> FloatArray:
        return self._one(t)[0].copy()

    def input(self, t: float) -> FloatArray:
        return self._one(t)[1].copy()

    def flat(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        f = self._one(t)[2]
        return f[0].copy(), f[1].copy(), f[2].copy()


def motorcycle_reference(
    path: str,
    *,
    speed: float,
    params: MotorcycleParams,
    size: float | None = None,
    waypoints: Sequence[Sequence[float]] | None = None,
    lean: Literal["exact", "quasi_static"] = "exact",
) -> MotorcycleReference:
    """The motorcycle reference `path` (one of MOTORCYCLE_PATHS) at `speed` [m/s]."""
    if not (speed > 0.0 and math.isfinite(speed)):
        raise ValueError(f"speed must be a positive number [m/s], got {speed}")
    if size is not None and not (size > 0.0 and math.isfinite(size)):
        raise ValueError(f"size must be a positive number [m], got {size}")
    if lean not in ("exact", "quasi_static"):
        raise ValueError(f"lean must be 'exact' or 'quasi_static', got {lean!r}")
    periodic = False
    curve: PlanarCurve
    match path:
        case "lane_change":
            W = size or 3.5
            curve = LateralCurve(((LANE_LEAD, LANE_LENGTH, W),), tau_end=LANE_LEAD + LANE_LENGTH)
            total = 2.0 * LANE_LEAD + LANE_LENGTH
        case "overtake":
            W = size or 3.5
            back = LANE_LEAD + LANE_LENGTH + OVERTAKE_ALONGSIDE
            curve = LateralCurve(
                ((LANE_LEAD, LANE_LENGTH, W), (back, LANE_LENGTH, -W)),
                tau_end=back + LANE_LENGTH,
            )
            total = back + LANE_LENGTH + LANE_LEAD
        case "circle":
            motion = curve_motion(CircleCurve(size or 20.0), speed=speed)
            sigma = 1.0 / (size or 20.0)
            phi_c = float(balance_lean(sigma, speed, 0.0, params))
            profile = LeanProfile(None, 0.0, True, math.sqrt(params.g / params.h), phi_c)
            return MotorcycleReference(
                "circle", motion, params, profile if lean == "exact" else None, None
            )
        case "slalom":
            curve = SlalomCurve(size or 1.5, SLALOM_WAVELENGTH)
            periodic = True
        case "waypoints":
            if waypoints is None:
                raise ValueError("path 'waypoints' needs waypoints (a list of [x, y] points)")
            curve = waypoint_curve(waypoints, degree=5)
        case _:
            raise ValueError(
                f"unknown motorcycle path {path!r}; valid paths: {', '.join(MOTORCYCLE_PATHS)}"
            )
    motion = curve_motion(curve, speed=speed)
    t_end = motion.timing.length / speed
    if path == "waypoints":
        total = motion.timing.length
    duration = None if periodic else total / speed
    exact: LeanProfile | None = None
    if lean == "exact":
        exact = solve_lean(motion, params, t_end=t_end, periodic=periodic)
    return MotorcycleReference(path, motion, params, exact, duration)
