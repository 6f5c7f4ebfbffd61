"""Compiled twin of the flatness controller's step (controllers/flatness.py, eqs. 7.48-7.55).

`CompiledFlatnessController` is `FlatnessController` with the PD law on the flat output
(eq. 7.65), the compensator (eq. 7.51), the xi integration and the singularity guard in one
kernel call.
"""

from __future__ import annotations

import numpy as np

from unimoto.controllers.base import StepInfo
from unimoto.controllers.flatness import FlatnessController
from unimoto.models.base import FloatArray, Reference
from unimoto.models.belief import Belief
from unimoto.models.compiled.jit import njit


@njit
def guard(xi: float, xi_min: float) -> tuple[float, bool]:
    """|xi| clamped at xi_min, sign kept (`FlatnessController._guard`)."""
    if abs(xi) >= xi_min:
        return xi, False
    sign = 1.0 if xi == 0.0 else np.sign(xi)
    return sign * xi_min, True


@njit
def step(
    x: FloatArray,
    vel_in: FloatArray,
    have_vel: bool,
    pos_d: FloatArray,
    vel_d: FloatArray,
    acc_d: FloatArray,
    xi0: float,
    kp: float,
    kd: float,
    dt: float,
    xi_min: float,
) -> tuple[float, float, float, bool]:
    """(v, omega, xi at the end of the period, singular)."""
    th = x[2]
    xi, singular_now = guard(xi0, xi_min)
    if have_vel:
        vel = vel_in
    else:
        vel = xi * np.array([np.cos(th), np.sin(th)])  # z3, z4 of eq. 7.52
    u12 = acc_d + kp * (pos_d - x[:2]) + kd * (vel_d - vel)  # eq. 7.65
    u1, u2 = u12[0], u12[1]
    c, s = np.cos(th), np.sin(th)  # eq. 7.51
    alpha = u1 * c + u2 * s
    omega = (u2 * c - u1 * s) / xi
    xi_next, singular_next = guard(xi + dt * alpha, xi_min)
    v = 0.5 * (xi + xi_next)
    return v, omega, xi_next, singular_now or singular_next


class CompiledFlatnessController(FlatnessController):
    """`FlatnessController` with its step compiled."""

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        pos_d, vel_d, acc_d = (np.asarray(a, dtype=np.float64) for a in ref.flat(t))
        x = np.ascontiguousarray(belief.x, dtype=np.float64)
        have_vel = belief.velocity is not None
        vel = np.asarray(belief.velocity if have_vel else pos_d, dtype=np.float64)
        v, omega, xi_next, singular = step(
            x, vel, have_vel, pos_d, vel_d, acc_d, self._xi, self.kp, self.kd, self.dt,
            self.xi_min,
        )  # fmt: skip
        self._xi = xi_next
        self._singular_events += int(singular)
        self._info = StepInfo(singular=singular)
        return np.array([v, omega])
