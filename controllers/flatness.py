"""Flatness-based tracking control of the unicycle (Sect. 7.3.2.2, eqs. 7.44-7.55, 7.65).

Flat output eta = (x, y). With an integrator xi on the speed (v = xi, xi_dot = alpha,
eq. 7.47) the unicycle becomes two double integrators (eq. 7.53):

  eta_ddot = M(theta, xi) (alpha, omega)',  M = [[cos th, -xi sin th], [sin th, xi cos th]]

(eq. 7.48; the seed prints (sin th, cos th) for the second column's (-sin th, cos th)).
The compensator inverts M (eq. 7.51; the seed's 7.49 prints M where M^-1 belongs):

  alpha = u1 cos th + u2 sin th,  omega = (u2 cos th - u1 sin th) / xi,

and the PD law on the double integrators (eqs. 7.54 / 7.65) is
  u1 = x_dd_d + kp (x_d - x) + kd (x_dot_d - x_dot), likewise for y,
with kp = p1 p2, kd = -(p1 + p2) from the closed-loop poles p1, p2 < 0 (eq. 7.55).

The controller integrates xi over its control period dt (xi_dot = alpha held) and sends
v = the mean of xi over the period, omega from the law. The compensator is singular at
xi = 0 (the vehicle at rest): |xi| is clamped at xi_min, sign kept, and the step flagged.
A path that stops and reverses (parking) passes through xi = 0: this controller does not
handle it (the harness refuses that combination).
"""

from __future__ import annotations

import numpy as np

from unimoto.controllers.base import StepInfo
from unimoto.models.base import FloatArray, Reference
from unimoto.models.belief import Belief


def gains_from_poles(p1: float, p2: float) -> tuple[float, float]:
    """(kp, kd) of s^2 + kd s + kp = (s - p1)(s - p2): kp = p1 p2, kd = -(p1 + p2) (eq. 7.55)."""
    if not (np.isfinite(p1) and np.isfinite(p2) and p1 < 0.0 and p2 < 0.0):
        raise ValueError(f"poles must be negative reals, got ({p1}, {p2})")
    return p1 * p2, -(p1 + p2)


def flat_accelerations(theta: float, xi: float, alpha: float, omega: float) -> FloatArray:
    """eta_ddot (2,) = M(theta, xi) (alpha, omega)' (eq. 7.48, corrected)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([c * alpha - xi * s * omega, s * alpha + xi * c * omega])


def compensator(theta: float, xi: float, u1: float, u2: float) -> tuple[float, float]:
    """(alpha = xi_dot [m/s^2], omega [rad/s]) from the flat inputs (u1, u2) (eq. 7.51)."""
    c, s = np.cos(theta), np.sin(theta)
    alpha = u1 * c + u2 * s
    omega = (u2 * c - u1 * s) / xi
    return float(alpha), float(omega)


def pd_law(
    pos: FloatArray,
    vel: FloatArray,
    pos_d: FloatArray,
    vel_d: FloatArray,
    acc_d: FloatArray,
    kp: float,
    kd: float,
) -> FloatArray:
    """(u1, u2) (2,) = acc_d + kp (pos_d - pos) + kd (vel_d - vel) (eqs. 7.54 / 7.65)."""
    return np.asarray(acc_d + kp * (pos_d - pos) + kd * (vel_d - vel), dtype=np.float64)


class FlatnessController:
    """Dynamic-feedback-linearizing tracking controller of the unicycle (Controller protocol).

    Keyword-only:
      dt: control period [s] (xi is integrated over it).
      poles: closed-loop poles (p1, p2) of both error dynamics [1/s], negative reals.
      xi_min: smallest |xi| [m/s] allowed (singularity guard).

    The velocity (x_dot, y_dot) comes from belief.velocity when the estimator provides it
    (the derivative-free KF does), else xi (cos th, sin th) with th = belief.x[2].
    """

    def __init__(
        self, *, dt: float, poles: tuple[float, float] = (-2.0, -3.0), xi_min: float = 0.1
    ) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if not xi_min > 0.0:
            raise ValueError(f"xi_min must be > 0, got {xi_min}")
        self.dt = float(dt)
        self.poles = (float(poles[0]), float(poles[1]))
        self.kp, self.kd = gains_from_poles(*self.poles)
        self.xi_min = float(xi_min)
        self._xi = 1.0
        self._info = StepInfo()
        self._singular_events = 0

    @property
    def xi(self) -> float:
        """The compensator state (the speed the controller commands) [m/s]."""
        return self._xi

    def reset(self, u0: FloatArray) -> None:
        """Start with xi = u0[0] (the reference speed); counters cleared."""
        self._xi = float(u0[0])
        self._info = StepInfo()
        self._singular_events = 0

    def _guard(self, xi: float) -> tuple[float, bool]:
        if abs(xi) >= self.xi_min:
            return xi, False
        sign = 1.0 if xi == 0.0 else float(np.sign(xi))
        return sign * self.xi_min, True

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        pos_d, vel_d, acc_d = (np.asarray(a, dtype=np.float64) for a in ref.flat(t))
        x = np.asarray(belief.x, dtype=np.float64)
        th = float(x[2])
        xi, singular_now = self._guard(self._xi)
        if belief.velocity is not None:
            vel = np.asarray(belief.velocity, dtype=np.float64)
        else:
            vel = xi * np.array([np.cos(th), np.sin(th)])  # z3, z4 of eq. 7.52
        u1, u2 = pd_law(x[:2], vel, pos_d, vel_d, acc_d, self.kp, self.kd)  # eq. 7.65
        alpha, omega = compensator(th, xi, u1, u2)  # eq. 7.51
        xi_next, singular_next = self._guard(xi + self.dt * alpha)  # xi_dot = alpha
        v = 0.5 * (xi + xi_next)  # mean of xi over the period (same sign, |v| >= xi_min)
        self._xi = xi_next
        singular = singular_now or singular_next
        self._singular_events += int(singular)
        self._info = StepInfo(singular=singular)
        return np.array([v, omega])

    @property
    def info(self) -> StepInfo:
        return self._info

    def singular_events(self) -> int:
        """Number of control steps at which xi was clamped at xi_min."""
        return self._singular_events
