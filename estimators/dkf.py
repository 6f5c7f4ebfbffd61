"""Derivative-free Kalman filter of the unicycle (Sect. 7.3.2.3, eqs. 7.57-7.58).

By flatness (eqs. 7.46-7.53) the unicycle is two double integrators in the flat output
(x, y): x_ddot = u1, y_ddot = u2. The standard Kalman filter (filterpy's KalmanFilter)
runs on the Brunovsky state z = (x, x_dot, y, y_dot) (eq. 7.57), with the exact
discretization over dt per axis

  F = [[1, dt], [0, 1]],  B = [dt^2 / 2, dt]',  Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]

(white acceleration noise of intensity q [m^2/s^3]). No Jacobian of the model is used.

The flat input is the acceleration of the applied unicycle input (v, omega):
  a = (v_dot cos th - v omega sin th, v_dot sin th + v omega cos th),
with v_dot = (v_k - v_{k-1}) / dt, the backward difference of successive inputs (the speed
step between two commands, spread over the period that follows it), and th the heading
at the middle of the period (th + omega dt / 2), which makes the rotation of the velocity
over the period exact to O(dt^3). The first predict after reset takes v_dot = 0 and
starts the velocity at v (cos th0, sin th0) (the vehicle moves as its input makes it move).

The heading is recovered by flatness, theta_v = atan2(y_dot, x_dot) (eq. 7.44), turned by pi
while the applied speed is negative (reversing). Near rest the direction of the velocity is
noise (its std is sigma_perp / speed, sigma_perp the velocity std across its direction), so
theta_v is not used raw: once per time step a scalar heading filter predicts
theta = theta + omega dt (the applied omega; variance + heading_var dt) and fuses theta_v with
variance sigma_perp^2 / speed^2. Moving, theta follows theta_v within a few steps; below
`speed_min`, or while the velocity estimate still points against the applied direction of
travel, theta is only dead-reckoned. So theta stays continuous through a stop and a
reversal. The covariance of (x, y, theta) is J P4 J' with J the Jacobian of the atan2 map,
its heading row rescaled to the heading filter's variance. The Belief carries the velocity
estimate (x_dot, y_dot).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unimoto.estimators.checks import (
    check_belief_init,
    check_idx,
    check_meas_std,
    check_measured_std,
)
from unimoto.estimators.propagation import meas_noise
from unimoto.models.base import FloatArray, Model, wrap_angle
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError

DEFAULT_ACCEL_INTENSITY = 0.05  # white-acceleration intensity per axis [m^2/s^3]
MEASURABLE = ("x", "y")
_ROWS = {0: 0, 1: 2}  # model state index (x, y) -> Brunovsky state index (x, y)


def check_channels(model: Model, measured: Sequence[str]) -> None:
    """Raise EstimatorError naming every measured channel other than x and y."""
    bad = [name for name in measured if name not in MEASURABLE]
    if bad:
        raise EstimatorError(
            "derivative-free KF fuses only the flat output (x, y); "
            f"it cannot measure {', '.join(bad)} (use ekf, hinf or ukf)"
        )


def brunovsky_matrices(dt: float, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """F (4 x 4), B (4 x 2), Q (4 x 4): exact discretization of eq. 7.58 over dt.

    q (2,): white acceleration noise intensity per axis [m^2/s^3].
    """
    F1 = np.array([[1.0, dt], [0.0, 1.0]])
    B1 = np.array([[0.5 * dt * dt], [dt]])
    Q1 = np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
    F = np.zeros((4, 4))
    B = np.zeros((4, 2))
    Q = np.zeros((4, 4))
    for axis in (0, 1):
        s = slice(2 * axis, 2 * axis + 2)
        F[s, s] = F1
        B[s, axis] = B1[:, 0]
        Q[s, s] = q[axis] * Q1
    return F, B, Q


def flat_acceleration(v: float, omega: float, v_dot: float, theta: float) -> FloatArray:
    """(x_ddot, y_ddot) (2,) of a unicycle at heading theta with speed v, v_dot, omega (7.48)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([v_dot * c - v * omega * s, v_dot * s + v * omega * c])


def velocity_heading(vel: FloatArray, P_vel: FloatArray, direction: float) -> tuple[float, float]:
    """(theta_v, var_v): the heading of vel (2,) by eq. 7.44 (+ pi when direction < 0) and
    its variance sigma_perp^2 / |vel|^2 from the velocity covariance P_vel (2 x 2)."""
    s2 = float(vel @ vel)
    perp = np.array([-vel[1], vel[0]])
    theta_v = float(np.arctan2(direction * vel[1], direction * vel[0]))
    return theta_v, float(perp @ P_vel @ perp) / (s2 * s2)


def fuse_heading(theta: float, var: float, theta_v: float, var_v: float) -> tuple[float, float]:
    """Scalar Kalman update of the heading (theta, var) by theta_v (var_v), innovation wrapped."""
    k = var / (var + var_v)
    return float(wrap_angle(theta + k * wrap_angle(theta_v - theta))), (1.0 - k) * var


def flat_to_pose(
    z: FloatArray, P4: FloatArray, theta: float, theta_var: float, speed_min: float
) -> tuple[FloatArray, FloatArray]:
    """(x, y, theta) (3,) and its covariance (3 x 3) from z = (x, x_dot, y, y_dot), P4 (4 x 4).

    The covariance is J P4 J', J the Jacobian of (x, y, atan2(y_dot, x_dot)) with the speed
    floored at speed_min, its heading row and column rescaled so that P[2, 2] = theta_var
    (the heading filter's variance; the rescaling keeps P positive semidefinite).
    """
    xd, yd = z[1], z[3]
    s2 = max(xd * xd + yd * yd, speed_min * speed_min)
    J = np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, -yd / s2, 0.0, xd / s2],
        ]
    )
    P = J @ P4 @ J.T
    scale = np.sqrt(theta_var / P[2, 2]) if P[2, 2] > 0.0 else 0.0
    P[2, :2] *= scale
    P[:2, 2] *= scale
    P[2, 2] = theta_var
    return np.array([z[0], z[2], theta]), P


class DerivativeFreeKF:
    """Derivative-free (flatness-based) Kalman filter of the unicycle (Estimator protocol).

    Keyword-only:
      model: the kinematic unicycle (states x, y, theta; inputs v, omega).
      meas_std: (3,) std per state [m, m, rad]; only x and y may be measured.
      process_var: float or (2,): white acceleration noise intensity per axis [m^2/s^3]
        (the Brunovsky model's process noise, per second).
      measure: the channels the sensors will deliver (checked here: only x, y).
      speed_min: below this estimated speed [m/s] the heading is only dead-reckoned.
      heading_var: heading process noise of the heading filter [rad^2/s].
      speed_std0: std of the initial speed [m/s] (the velocity starts from the first input).
    """

    def __init__(
        self,
        *,
        model: Model,
        meas_std: Sequence[float] | FloatArray,
        process_var: float | Sequence[float] | FloatArray = DEFAULT_ACCEL_INTENSITY,
        measure: Sequence[str] = MEASURABLE,
        speed_min: float = 0.05,
        heading_var: float = 0.01,
        speed_std0: float = 0.1,
    ) -> None:
        if model.state_names[:3] != ("x", "y", "theta") or model.input_names != ("v", "omega"):
            raise EstimatorError(
                "derivative-free KF is written for the kinematic unicycle "
                f"(states x, y, theta; inputs v, omega), not {model.name}"
            )
        check_channels(model, measure)
        self.model = model
        self.meas_std = check_meas_std(meas_std, model.n)
        q = np.asarray(process_var, dtype=np.float64)
        if q.ndim > 1 or (q.ndim == 1 and q.shape != (2,)):
            raise EstimatorError(f"process_var must be a float or (2,) (per axis), got {q.shape}")
        self.q = np.broadcast_to(q, (2,)).copy()
        if not np.all(np.isfinite(self.q)) or np.any(self.q < 0):
            raise EstimatorError(f"process_var must be finite and >= 0, got {self.q}")
        self.speed_min = float(speed_min)
        self.heading_var = float(heading_var)
        self.speed_std0 = float(speed_std0)
        from filterpy.kalman import KalmanFilter  # filterpy loads scipy.stats: on use

        self._kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=2)
        self._theta = 0.0
        self._theta_var0 = 0.0
        self._theta_var = 0.0
        self._v_prev: float | None = None
        self._direction = 1.0
        self._started = False

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        """Position from x0 (3,), P0 (3 x 3); the velocity is set by the first predict."""
        x, P = check_belief_init(x0, P0, 3)
        self._kf.x = np.array([x[0], 0.0, x[1], 0.0])
        P4 = np.zeros((4, 4))
        pos = [0, 2]
        P4[np.ix_(pos, pos)] = P[:2, :2]
        P4[1, 1] = P4[3, 3] = self.speed_std0**2
        self._kf.P = P4
        self._theta = float(wrap_angle(x[2]))
        self._theta_var0 = float(P[2, 2])
        self._theta_var = float(P[2, 2])
        self._v_prev = None
        self._direction = 1.0
        self._started = False
        return self.belief

    def _start_velocity(self, v: float) -> None:
        """Velocity v (cos th0, sin th0) with the covariance of (v, th0) mapped linearly."""
        c, s = np.cos(self._theta), np.sin(self._theta)
        T = np.array([[c, -v * s], [s, v * c]])  # d(x_dot, y_dot) / d(v, theta)
        Pv = T @ np.diag([self.speed_std0**2, self._theta_var0]) @ T.T
        vel = [1, 3]
        self._kf.x[vel] = [v * c, v * s]
        P4 = np.array(self._kf.P)
        P4[vel, :] = 0.0
        P4[:, vel] = 0.0
        P4[np.ix_(vel, vel)] = Pv
        self._kf.P = P4
        self._started = True

    def predict(self, u: FloatArray, dt: float) -> Belief:
        v, omega = float(u[0]), float(u[1])
        if not self._started:
            self._start_velocity(v)
        v_dot = 0.0 if self._v_prev is None else (v - self._v_prev) / dt
        a = flat_acceleration(v, omega, v_dot, self._theta + 0.5 * omega * dt)
        F, B, Q = brunovsky_matrices(dt, self.q)
        self._kf.predict(u=a, B=B, F=F, Q=Q)  # z^- = F z + B a; P^- = F P F' + Q
        self._v_prev = v
        if v != 0.0:
            self._direction = float(np.sign(v))
        self._heading_step(omega, dt)
        return self.belief

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        i, zz = check_idx(idx, z, 3)
        if i.size == 0:
            return self.belief
        check_channels(self.model, [self.model.state_names[k] for k in i])
        check_measured_std(self.meas_std, i, self.model.state_names)
        R = meas_noise(self.meas_std, i)
        H = np.zeros((i.size, 4))
        H[np.arange(i.size), [_ROWS[int(k)] for k in i]] = 1.0  # eq. 7.57's C, rows named by idx
        self._kf.update(zz, R=R, H=H)
        return self.belief

    def _heading_step(self, omega: float, dt: float) -> None:
        """Heading filter: dead-reckon by omega dt, then fuse the flat heading (eq. 7.44)."""
        theta = float(wrap_angle(self._theta + omega * dt))
        var = self._theta_var + self.heading_var * dt
        vel = np.array([self._kf.x[1], self._kf.x[3]])
        along = self._direction * (vel[0] * np.cos(theta) + vel[1] * np.sin(theta))
        # Fuse only when moving, and not while the estimate still lags a change of direction.
        if np.hypot(vel[0], vel[1]) >= self.speed_min and along > 0.0:
            P_vel = np.array(self._kf.P)[np.ix_([1, 3], [1, 3])]
            theta_v, var_v = velocity_heading(vel, P_vel, self._direction)
            theta, var = fuse_heading(theta, var, theta_v, var_v)
        self._theta, self._theta_var = theta, var

    @property
    def belief(self) -> Belief:
        z = np.array(self._kf.x, dtype=np.float64)
        x, P = flat_to_pose(z, np.array(self._kf.P), self._theta, self._theta_var, self.speed_min)
        velocity = np.array([z[1], z[3]]) if self._started else None
        return Belief(x, P, velocity)
