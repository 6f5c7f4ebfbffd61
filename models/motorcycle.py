"""Riderless motorcycle: the 7-state joint kinematic-dynamic model of Sect. 7.4.2.

f, G and the Jacobians are kernels (models/kernel.py) over the parameter vector
`MotorcycleParams.vector()`: one source, run as written or compiled.

The equations are the seed's eqs. 7.66-7.73 in the corrected form of docs/mathematics.md
(the seed's 7.69 has cos(psi) for cos(phi) and h psi_ddot for b psi_ddot, 7.71 an extra
cos(x4) inside the bracket, 7.73 drops 1/h in row 5 of G). The Jacobians (the seed's
7.74-7.78) are re-derived here and tested against finite differences.

Opt-in terms (MotorcycleParams.kappa, .lean_steer; off by default, and then the
arithmetic is the seed's, bit for bit): a factor (1 + kappa) on the centripetal term (the
wheels' gyroscopic roll moment, the tyres' crown), and lean-steer kinematics
sigma = tan(delta) / (p cos phi).

States x = (x [m], y [m], psi [rad], phi [rad], phi_dot [rad/s], v [m/s], delta [rad]),
phi positive leaning right (to the outside of a left turn).
Inputs u = (v_dot [m/s^2], delta_dot [rad/s]).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from unimoto.models.base import MOTORCYCLE, FloatArray, Model
from unimoto.models.kernel import kernel
from unimoto.models.primitives import power, tan

STATE_NAMES = ("x", "y", "psi", "phi", "phi_dot", "v", "delta")
INPUT_NAMES = ("v_dot", "delta_dot")
ANGLE_STATES = (2, 3, 6)


@dataclass(frozen=True)
class MotorcycleParams:
    p: float = 1.4  # wheelbase [m]
    b: float = 0.6  # horizontal distance of the CoM ahead of the rear contact [m]
    h: float = 0.55  # CoM height above the ground [m]
    g: float = 9.81  # gravity [m/s^2]
    # Opt-in model terms (defaults reproduce the seed's point-mass model bit for bit):
    # kappa scales the centripetal roll term by (1 + kappa). Its parts: I_s / (m h r_w), the
    # wheels' gyroscopic ratio (I_s: both wheels' spin inertias, r_w: wheel radius, m: total
    # mass), and a / (h - a), the tyres' crown (a: crown radius at the contact).
    kappa: float = 0.0
    # lean_steer: the path curvature is sigma = tan(delta) / (p cos(phi)) (lean-steer
    # kinematics) instead of tan(delta) / p.
    lean_steer: bool = False

    def vector(self) -> FloatArray:
        """The parameters as the kernels take them: (p, b, h, g, kappa, lean_steer)."""
        return np.array([self.p, self.b, self.h, self.g, self.kappa, float(self.lean_steer)])


@kernel
def drift(x: FloatArray, prm: FloatArray) -> FloatArray:
    """The drift f(x) (7,) of eq. 7.72 (corrected eq. 7.73, first vector); prm = `vector()`.

    Row 5: h phi_ddot = g sin phi + cos phi [(1 + kappa + h sigma sin phi) sigma v^2
    + b psi_ddot], psi_ddot = d/dt (v sigma). With lean_steer, sigma = tan(delta) / (p cos phi)
    and psi_ddot holds v sigma tan(phi) phi_dot, which is not an input term: it is drift.
    """
    P, b, h, g, kappa = prm[0], prm[1], prm[2], prm[3], prm[4]
    lean_steer = prm[5] != 0.0
    psi, phi, phi_dot, v, delta = x[2], x[3], x[4], x[5], x[6]
    sigma = tan(delta) / P  # path curvature [1/m]
    if lean_steer:
        sigma = sigma / np.cos(phi)
    s4, c4 = np.sin(phi), np.cos(phi)
    num = g * s4 + c4 * (1.0 + kappa + h * sigma * s4) * sigma * power(v, 2.0)
    if lean_steer:
        # b cos(phi) * (d sigma / d phi) v phi_dot, d sigma / d phi = sigma tan(phi).
        num = num + b * c4 * v * sigma * tan(phi) * phi_dot
    d = np.empty(7)
    d[0] = v * np.cos(psi)
    d[1] = v * np.sin(psi)
    d[2] = v * sigma
    d[3] = phi_dot
    d[4] = num / h
    d[5] = 0.0
    d[6] = 0.0
    return d


@kernel
def input_gain(x: FloatArray, prm: FloatArray) -> FloatArray:
    """G(x) (7 x 2) of eq. 7.72 (corrected eq. 7.73: the 1/h of row 5 restored).

    With lean_steer the cos x4 of row 5 cancels the 1 / cos x4 of sigma: row 5 is then
    (b/h) (tan x7 / p, x6 / (p cos^2 x7)).
    """
    P, b, h = prm[0], prm[1], prm[2]
    phi, v, delta = x[3], x[5], x[6]
    c4, c7 = np.cos(phi), np.cos(delta)
    G = np.zeros((7, 2))
    if prm[5] != 0.0:
        G[4, 0] = b * tan(delta) / (P * h)  # (b/h) cos x4 sigma
        G[4, 1] = b * v / (P * h * power(c7, 2.0))  # (b/h) cos x4 x6 d sigma / d x7
    else:
        G[4, 0] = b * c4 * tan(delta) / (P * h)  # (b/h) cos x4 tan x7 / p
        G[4, 1] = b * c4 * v / (P * h * power(c7, 2.0))  # (b/h) cos x4 x6 / (p cos^2 x7)
    G[5, 0] = 1.0  # x6_dot = u1
    G[6, 1] = 1.0  # x7_dot = u2
    return G


@kernel
def f(x: FloatArray, u: FloatArray, prm: FloatArray) -> FloatArray:
    """x_dot = f(x) + G(x) u (eqs. 7.71-7.72, corrected: docs/mathematics.md). Shapes (7,), (2,)."""
    return drift(x, prm) + input_gain(x, prm) @ u


@kernel
def jacobians(x: FloatArray, u: FloatArray, prm: FloatArray) -> tuple[FloatArray, FloatArray]:
    """A = d/dx [f(x) + G(x) u] (7 x 7) and B = G(x) (7 x 2) at (x, u): eqs. 7.74-7.78.

    Row 5 is F5 = (1/h) { g sin x4 + cos x4 [K + M] } with
    K = (1 + kappa + h sigma sin x4) sigma x6^2 and M = b (u1 sigma + u2 x6 / (p cos^2 x7)),
    sigma = tan(x7) / p, sigma' = d sigma / d x7 = 1 / (p cos^2 x7).
    With lean_steer rows 3 and 5 are those of `_lean_steer_rows` instead.
    """
    P, b, h, g, kappa = prm[0], prm[1], prm[2], prm[3], prm[4]
    psi, phi, v, delta = x[2], x[3], x[5], x[6]
    u1, u2 = u[0], u[1]
    s3, c3 = np.sin(psi), np.cos(psi)
    A = np.zeros((7, 7))
    # Row 1: x1_dot = x6 cos x3.
    A[0, 2] = -v * s3  # d/dx3 = -x6 sin x3
    A[0, 5] = c3  # d/dx6 = cos x3
    # Row 2: x2_dot = x6 sin x3.
    A[1, 2] = v * c3  # d/dx3 = x6 cos x3
    A[1, 5] = s3  # d/dx6 = sin x3
    # Row 4: x4_dot = x5.
    A[3, 4] = 1.0
    if prm[5] != 0.0:
        _lean_steer_rows(A, x, u, prm)
        return A, input_gain(x, prm)
    s4, c4 = np.sin(phi), np.cos(phi)
    s7, c7 = np.sin(delta), np.cos(delta)
    sigma = tan(delta) / P
    dsigma = 1.0 / (P * power(c7, 2.0))  # d sigma / d x7
    K = (1.0 + kappa + h * sigma * s4) * sigma * power(v, 2.0)
    M = b * (u1 * sigma + u2 * v / (P * power(c7, 2.0)))
    # Row 3: x3_dot = x6 tan(x7) / p.
    A[2, 5] = sigma  # d/dx6 = tan(x7) / p
    A[2, 6] = v * dsigma  # d/dx7 = x6 / (p cos^2 x7)
    # Row 5: d/dx4 = (1/h) { g cos x4 - sin x4 [K + M] + cos x4 dK/dx4 },
    #        dK/dx4 = h sigma^2 x6^2 cos x4 (kappa-free; K holds kappa).
    A[4, 3] = (g * c4 - s4 * (K + M) + c4 * h * power(sigma, 2.0) * power(v, 2.0) * c4) / h
    # d/dx6 = (1/h) cos x4 [ 2 sigma x6 (1 + kappa + h sigma sin x4) + b u2 / (p cos^2 x7) ].
    A[4, 5] = (
        c4 * (2.0 * sigma * v * (1.0 + kappa + h * sigma * s4) + b * u2 / (P * power(c7, 2.0)))
    ) / h
    # d/dx7 = (1/h) cos x4 [ sigma' x6^2 (1 + kappa + 2 h sigma sin x4)
    #                        + b (u1 sigma' + 2 u2 x6 sin x7 / (p cos^3 x7)) ].
    dK7 = dsigma * power(v, 2.0) * (1.0 + kappa + 2.0 * h * sigma * s4)
    dM7 = b * (u1 * dsigma + 2.0 * u2 * v * s7 / (P * power(c7, 3.0)))
    A[4, 6] = c4 * (dK7 + dM7) / h
    # Rows 6, 7: x6_dot = u1, x7_dot = u2 do not depend on x.
    return A, input_gain(x, prm)


@kernel
def _lean_steer_rows(A: FloatArray, x: FloatArray, u: FloatArray, prm: FloatArray) -> None:
    """Rows 3 and 5 of A with lean_steer: sigma = q / cos x4, q = tan(x7) / p,
    q' = 1 / (p cos^2 x7).

    cos x4 sigma = q and sigma sin x4 = q tan x4, so row 5 expands to
    h F5 = g sin x4 + (1 + kappa) q x6^2 + h q^2 tan(x4) x6^2 + b q tan(x4) x5 x6
           + b q u1 + b x6 u2 q'        (the last two: G(x) u; the rest: drift).
    """
    P, b, h, g, k = prm[0], prm[1], prm[2], prm[3], prm[4]
    phi, phi_dot, v, delta = x[3], x[4], x[5], x[6]
    u1, u2 = u[0], u[1]
    c4, t4 = np.cos(phi), tan(phi)
    s7, c7 = np.sin(delta), np.cos(delta)
    q = tan(delta) / P
    dq = 1.0 / (P * power(c7, 2.0))  # d q / d x7
    sigma = q / c4
    # Row 3: x3_dot = x6 q / cos x4.
    A[2, 3] = v * sigma * t4  # d/dx4 = x6 q sin x4 / cos^2 x4 (sigma depends on x4)
    A[2, 5] = sigma  # d/dx6 = q / cos x4
    A[2, 6] = v * dq / c4  # d/dx7 = x6 q' / cos x4
    # Row 5 (tan' = 1 / cos^2):
    # d/dx4 = (1/h) [ g cos x4 + (h q^2 x6^2 + b q x5 x6) / cos^2 x4 ].
    A[4, 3] = (
        g * c4 + (h * power(q, 2.0) * power(v, 2.0) + b * q * phi_dot * v) / power(c4, 2.0)
    ) / h
    # d/dx5 = (1/h) b q tan(x4) x6 (the phi_dot term of psi_ddot).
    A[4, 4] = b * q * t4 * v / h
    # d/dx6 = (1/h) [ 2 (1 + kappa) q x6 + 2 h q^2 tan(x4) x6 + b q tan(x4) x5 + b u2 q' ].
    A[4, 5] = (
        2.0 * (1.0 + k) * q * v + 2.0 * h * power(q, 2.0) * t4 * v + b * q * t4 * phi_dot
    ) / h
    A[4, 5] += b * u2 * dq / h
    # d/dx7 = (1/h) q' [ (1 + kappa) x6^2 + 2 h q tan(x4) x6^2 + b tan(x4) x5 x6 + b u1 ]
    #         + (1/h) b x6 u2 2 sin x7 / (p cos^3 x7).
    A[4, 6] = (
        dq
        * (
            (1.0 + k) * power(v, 2.0)
            + 2.0 * h * q * t4 * power(v, 2.0)
            + b * t4 * phi_dot * v
            + b * u1
        )
        / h
    )
    A[4, 6] += b * v * u2 * 2.0 * s7 / (P * power(c7, 3.0) * h)


def lean_residual(phi: float, sigma: float, v: float, p: MotorcycleParams) -> float:
    """g sin(phi) + cos(phi) (1 + kappa + h sigma sin(phi)) sigma v^2 (docs/mathematics.md) [m/s^2].

    sigma is the path curvature; lean_steer changes only which delta gives it.
    """
    s, c = np.sin(phi), np.cos(phi)
    return float(p.g * s + c * (1.0 + p.kappa + p.h * sigma * s) * sigma * v**2)


def lean_for_turn(sigma: float, v: float, p: MotorcycleParams) -> float:
    """Quasi-static lean phi [rad] on a turn of curvature sigma [1/m] at speed v [m/s].

    Solves g sin(phi) + cos(phi) (1 + kappa + h sigma sin(phi)) sigma v^2 = 0 (row 5 of eq.
    7.71 with phi_ddot = 0 and psi_ddot = 0) exactly, by a bracketed root find on phi in
    (-pi/2, 0) for sigma > 0 (a left turn: lean left, phi < 0) and on (0, pi/2) for sigma < 0.
    The steering angle of that turn is atan(p sigma), or atan(p sigma cos(phi)) with lean_steer.
    """
    k = sigma * v**2
    if k == 0.0:
        return 0.0
    sign = -1.0 if k > 0.0 else 1.0
    # The residual is +-(1 + kappa) k at phi = 0 and -+g at phi = -+pi/2: a sign change on the
    # bracket. With theta = |phi| it reads
    # -g sin(theta) + cos(theta) (1 + kappa - h |sigma| sin(theta)) |k|,
    # strictly decreasing while the last bracket is positive and negative beyond: one root.
    from scipy.optimize import brentq  # here: scipy.optimize is slow to import, and a
    # unicycle run, which imports this module too, never needs it

    root = brentq(lean_residual, 0.0, sign * 0.5 * np.pi, args=(sigma, v, p), xtol=1e-15)
    return float(root)


def motorcycle_model(p: MotorcycleParams | None = None) -> Model:
    """The corrected 7-state model as the `Model` bundle controllers and estimators use."""
    prm = (p or MotorcycleParams()).vector()
    return Model(
        name="motorcycle",
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        angle_states=ANGLE_STATES,
        f=partial(f, prm=prm),
        jacobians=partial(jacobians, prm=prm),
        code=MOTORCYCLE,
        prm=prm,
    )
