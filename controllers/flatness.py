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

One source: the step is the kernel `step` on a `FlatnessRecord` (the gains, dt, xi_min,
and the state xi and the count of singular steps, arrays updated in place), run as
written or compiled (`STEP`) on the controller's `backend`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from unimoto.controllers.base import StepInfo
from unimoto.models.base import FloatArray, Reference
from unimoto.models.belief import Belief
from unimoto.models.kernel import Backend, Entry, kernel


def gains_from_poles(p1: float, p2: float) -> tuple[float, float]:
    """(kp, kd) of s^2 + kd s + kp = (s - p1)(s - p2): kp = p1 p2, kd = -(p1 + p2) (eq. 7.55)."""
    if not (np.isfinite(p1) and np.isfinite(p2) and p1 < 0.0 and p2 < 0.0):
        raise ValueError(f"poles must be negative reals, got ({p1}, {p2})")
    return p1 * p2, -(p1 + p2)


@kernel
def flat_accelerations(theta: float, xi: float, alpha: float, omega: float) -> FloatArray:
    """eta_ddot (2,) = M(theta, xi) (alpha, omega)' (eq. 7.48, corrected)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([c * alpha - xi * s * omega, s * alpha + xi * c * omega])


@kernel
def compensator(theta: float, xi: float, u1: float, u2: float) -> tuple[float, float]:
    """(alpha = xi_dot [m/s^2], omega [rad/s]) from the flat inputs (u1, u2) (eq. 7.51)."""
    c, s = np.cos(theta), np.sin(theta)
    alpha = u1 * c + u2 * s
    omega = (u2 * c - u1 * s) / xi
    return float(alpha), float(omega)


@kernel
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
    return acc_d + kp * (pos_d - pos) + kd * (vel_d - vel)


class FlatnessRecord(NamedTuple):
    """The flatness controller as its kernel takes it.

    kp, kd: the PD gains (eq. 7.55); dt: control period [s]; xi_min: smallest |xi| [m/s].
    State (arrays updated in place): xi (1,) the compensator state [m/s];
    singular_events (1,) int64, the steps at which xi was clamped.
    """

    kp: float
    kd: float
    dt: float
    xi_min: float
    xi: FloatArray
    singular_events: np.ndarray


def make_record(*, kp: float, kd: float, dt: float, xi_min: float, xi: float) -> FlatnessRecord:
    """A record with the kernel's types, at xi with no singular step counted."""
    return FlatnessRecord(
        float(kp), float(kd), float(dt), float(xi_min), np.full(1, float(xi)),
        np.zeros(1, dtype=np.int64),
    )  # fmt: skip


@kernel
def guard(xi: float, xi_min: float) -> tuple[float, bool]:
    """|xi| clamped at xi_min, sign kept; (xi, whether it was clamped)."""
    if abs(xi) >= xi_min:
        return xi, False
    sign = 1.0 if xi == 0.0 else float(np.sign(xi))
    return sign * xi_min, True


@kernel
def step(
    rec: FlatnessRecord,
    x: FloatArray,
    vel_in: FloatArray,
    have_vel: bool,
    pos_d: FloatArray,
    vel_d: FloatArray,
    acc_d: FloatArray,
) -> tuple[FloatArray, bool]:
    """(u = (v, omega) (2,), singular) at the estimate x (3,) on the flat reference pos_d,
    vel_d, acc_d (2,) each; vel_in (2,): the estimated velocity, read where have_vel (else
    xi (cos th, sin th)). xi is integrated over dt (xi_dot = alpha held) and v is its mean
    over the period."""
    th = x[2]
    xi, singular_now = guard(rec.xi[0], rec.xi_min)
    if have_vel:
        vel = vel_in
    else:
        vel = xi * np.array([np.cos(th), np.sin(th)])  # z3, z4 of eq. 7.52
    u12 = pd_law(x[:2], vel, pos_d, vel_d, acc_d, rec.kp, rec.kd)  # eq. 7.65
    alpha, omega = compensator(th, xi, u12[0], u12[1])  # eq. 7.51
    xi_next, singular_next = guard(xi + rec.dt * alpha, rec.xi_min)  # xi_dot = alpha
    v = 0.5 * (xi + xi_next)  # mean of xi over the period (same sign, |v| >= xi_min)
    rec.xi[0] = xi_next
    singular = singular_now or singular_next
    if singular:
        rec.singular_events[0] += 1
    u = np.empty(2)
    u[0] = v
    u[1] = omega
    return u, singular


STEP = Entry(step)


class FlatnessController:
    """Dynamic-feedback-linearizing tracking controller of the unicycle (Controller protocol).

    Keyword-only:
      dt: control period [s] (xi is integrated over it).
      poles: closed-loop poles (p1, p2) of both error dynamics [1/s], negative reals.
      xi_min: smallest |xi| [m/s] allowed (singularity guard).
      backend: where the step's kernel runs ("compiled" or "interpreted").

    The velocity (x_dot, y_dot) comes from belief.velocity when the estimator provides it
    (the derivative-free KF does), else xi (cos th, sin th) with th = belief.x[2].
    """

    def __init__(
        self,
        *,
        dt: float,
        poles: tuple[float, float] = (-2.0, -3.0),
        xi_min: float = 0.1,
        backend: Backend = "compiled",
    ) -> None:
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        if not xi_min > 0.0:
            raise ValueError(f"xi_min must be > 0, got {xi_min}")
        if backend not in ("compiled", "interpreted"):
            raise ValueError(f"backend must be compiled|interpreted, got {backend!r}")
        self.dt = float(dt)
        self.poles = (float(poles[0]), float(poles[1]))
        self.kp, self.kd = gains_from_poles(*self.poles)
        self.xi_min = float(xi_min)
        self.backend: Backend = backend
        self._start(1.0)

    def _start(self, xi: float) -> None:
        self.record = make_record(kp=self.kp, kd=self.kd, dt=self.dt, xi_min=self.xi_min, xi=xi)
        self._info = StepInfo()

    @property
    def xi(self) -> float:
        """The compensator state (the speed the controller commands) [m/s]."""
        return float(self.record.xi[0])

    def reset(self, u0: FloatArray) -> None:
        """Start with xi = u0[0] (the reference speed); counters cleared."""
        self._start(float(u0[0]))

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        f64 = np.float64
        pos_d, vel_d, acc_d = (np.ascontiguousarray(a, dtype=f64) for a in ref.flat(t))
        x = np.ascontiguousarray(belief.x, dtype=f64)
        have_vel = belief.velocity is not None
        vel = np.ascontiguousarray(belief.velocity if have_vel else pos_d, dtype=f64)
        u, singular = STEP.run(self.backend)(self.record, x, vel, have_vel, pos_d, vel_d, acc_d)
        self._info = StepInfo(singular=bool(singular))
        return u  # type: ignore[no-any-return]

    @property
    def info(self) -> StepInfo:
        return self._info

    def singular_events(self) -> int:
        """Number of control steps at which xi was clamped at xi_min."""
        return int(self.record.singular_events[0])
