"""Derivative-free Kalman filter of the unicycle (Sect. 7.3.2.3, eqs. 7.57-7.58).

By flatness (eqs. 7.46-7.53) the unicycle is two double integrators in the flat output
(x, y): x_ddot = u1, y_ddot = u2. A standard Kalman filter runs on the Brunovsky state
z = (x, x_dot, y, y_dot) (eq. 7.57), with the exact discretization over dt per axis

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

One source (models/kernel.py): every step is a kernel over a `DkfRecord` (parameters and
state, updated in place); the Kalman steps keep filterpy's KalmanFilter arithmetic
(x = F x + B u, P = F P F' + Q; K = P H' S^-1 with S^-1 as numpy's inv, Joseph form), so
both backends give the numbers filterpy gave. `DerivativeFreeKF` builds the record and
runs the kernels through entries on its backend; a kernel's failure is a status code
(`OK`, `BAD_CHANNEL`, ...) that `_ERRORS` turns into the exception the filter raised before.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from unimoto.estimators.checks import check_belief_init, check_idx, check_meas_std
from unimoto.models import linalg, vehicles
from unimoto.models.base import FloatArray, Model
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError
from unimoto.models.kernel import DEFAULT_BACKEND, Backend, entry, kernel
from unimoto.models.primitives import arctan2, power

DEFAULT_ACCEL_INTENSITY = 0.05  # white-acceleration intensity per axis [m^2/s^3]
MEASURABLE = ("x", "y")

# Status codes of the kernels (turned into exceptions by `_ERRORS`).
OK = 0
BAD_CHANNEL = 1  # a measured index other than x (0) and y (1)
BAD_STD = 2  # a measured channel's meas_std is not finite and > 0
SINGULAR = 3  # the innovation covariance S is singular (numpy's inv would raise)


class DkfRecord(NamedTuple):
    """Parameters and state of the derivative-free KF; arrays updated in place.

    q: (2,) white acceleration intensity per axis [m^2/s^3].
    meas_std: (3,) measurement std per state [m, m, rad] (x, y used).
    speed_min: below this estimated speed [m/s] the heading is only dead-reckoned.
    heading_var: heading process noise of the heading filter [rad^2/s].
    speed_std0: std of the initial speed [m/s].
    z: (4,) Brunovsky state (x, x_dot, y, y_dot).
    P: (4 x 4) its covariance.
    theta, theta_var: (1,) the heading filter's heading [rad] and variance [rad^2].
    theta_var0: (1,) the heading variance at reset (for the start of the velocity).
    v_prev: (1,) the previous applied speed [m/s] (valid when has_v_prev[0]).
    has_v_prev: (1,) bool, a predict ran since reset.
    direction: (1,) +1 / -1, the sign of the last non-zero applied speed.
    started: (1,) bool, the velocity was started by the first predict.
    """

    q: FloatArray
    meas_std: FloatArray
    speed_min: float
    heading_var: float
    speed_std0: float
    z: FloatArray
    P: FloatArray
    theta: FloatArray
    theta_var: FloatArray
    theta_var0: FloatArray
    v_prev: FloatArray
    has_v_prev: np.ndarray
    direction: FloatArray
    started: np.ndarray


def record(
    q: FloatArray, meas_std: FloatArray, speed_min: float, heading_var: float, speed_std0: float
) -> DkfRecord:
    """A DkfRecord with these parameters and a zero state (call `reset` before a step)."""
    return DkfRecord(
        q=np.ascontiguousarray(q, dtype=np.float64),
        meas_std=np.ascontiguousarray(meas_std, dtype=np.float64),
        speed_min=float(speed_min),
        heading_var=float(heading_var),
        speed_std0=float(speed_std0),
        z=np.zeros(4),
        P=np.zeros((4, 4)),
        theta=np.zeros(1),
        theta_var=np.zeros(1),
        theta_var0=np.zeros(1),
        v_prev=np.zeros(1),
        has_v_prev=np.zeros(1, dtype=np.bool_),
        direction=np.ones(1),
        started=np.zeros(1, dtype=np.bool_),
    )


def check_channels(model: Model, measured: Sequence[str]) -> None:
    """Raise EstimatorError naming every measured channel other than x and y."""
    if any(name not in MEASURABLE for name in measured):
        raise _channel_error(measured)


# --------------------------------------------------------------------------- the pieces


@kernel
def brunovsky_matrices(dt: float, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """F (4 x 4), B (4 x 2), Q (4 x 4): exact discretization of eq. 7.58 over dt.

    q (2,): white acceleration noise intensity per axis [m^2/s^3].
    """
    b0 = 0.5 * dt * dt  # B1 = [dt^2 / 2, dt]'
    q00 = power(dt, 3.0) / 3.0  # Q1 = [[dt^3/3, dt^2/2], [dt^2/2, dt]]
    q01 = power(dt, 2.0) / 2.0
    F = np.zeros((4, 4))
    B = np.zeros((4, 2))
    Q = np.zeros((4, 4))
    for axis in range(2):
        r = 2 * axis
        F[r, r] = 1.0
        F[r, r + 1] = dt
        F[r + 1, r + 1] = 1.0
        B[r, axis] = b0
        B[r + 1, axis] = dt
        Q[r, r] = q[axis] * q00
        Q[r, r + 1] = q[axis] * q01
        Q[r + 1, r] = q[axis] * q01
        Q[r + 1, r + 1] = q[axis] * dt
    return F, B, Q


@kernel
def flat_acceleration(v: float, omega: float, v_dot: float, theta: float) -> FloatArray:
    """(x_ddot, y_ddot) (2,) of a unicycle at heading theta with speed v, v_dot, omega (7.48)."""
    c, s = np.cos(theta), np.sin(theta)
    a = np.empty(2)
    a[0] = v_dot * c - v * omega * s
    a[1] = v_dot * s + v * omega * c
    return a


@kernel
def velocity_heading(vel: FloatArray, P_vel: FloatArray, direction: float) -> tuple[float, float]:
    """(theta_v, var_v): the heading of vel (2,) by eq. 7.44 (+ pi when direction < 0) and
    its variance sigma_perp^2 / |vel|^2 from the velocity covariance P_vel (2 x 2)."""
    s2 = vel @ vel
    perp = np.empty(2)
    perp[0] = -vel[1]
    perp[1] = vel[0]
    theta_v = arctan2(direction * vel[1], direction * vel[0])
    var_v: float = perp @ P_vel @ perp / (s2 * s2)  # type: ignore[assignment]
    return theta_v, var_v


@kernel
def fuse_heading(theta: float, var: float, theta_v: float, var_v: float) -> tuple[float, float]:
    """Scalar Kalman update of the heading (theta, var) by theta_v (var_v), innovation wrapped."""
    k = var / (var + var_v)
    return vehicles.wrap(theta + k * vehicles.wrap(theta_v - theta)), (1.0 - k) * var


@kernel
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
    J = np.zeros((3, 4))
    J[0, 0] = 1.0
    J[1, 2] = 1.0
    J[2, 1] = -yd / s2
    J[2, 3] = xd / s2
    P = J @ P4 @ J.T
    scale = math.sqrt(theta_var / P[2, 2]) if P[2, 2] > 0.0 else 0.0
    for i in range(2):
        P[2, i] *= scale
        P[i, 2] *= scale
    P[2, 2] = theta_var
    x = np.empty(3)
    x[0] = z[0]
    x[1] = z[2]
    x[2] = theta
    return x, P


@kernel
def kf_predict(
    z: FloatArray, P: FloatArray, a: FloatArray, F: FloatArray, B: FloatArray, Q: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Time update of the Brunovsky filter: z^- = F z + B a; P^- = F P F' + Q (filterpy)."""
    return np.dot(F, z) + np.dot(B, a), np.dot(np.dot(F, P), F.T) + Q


@kernel
def kf_update(
    z: FloatArray, P: FloatArray, y_meas: FloatArray, R: FloatArray, H: FloatArray
) -> tuple[int, FloatArray, FloatArray]:
    """(status, z, P) after fusing y_meas (k,) = H z + noise (R (k x k)); filterpy's update:
    K = P H' S^-1, the Joseph form for P. SINGULAR (z, P unchanged) when S is."""
    k = H.shape[0]
    y = y_meas - np.dot(H, z)
    PHT = np.dot(P, H.T)
    S = np.dot(H, PHT) + R
    info, SI = linalg.gesv(S, np.eye(k))  # numpy's inv: dgesv with B = I
    if info != 0:
        return SINGULAR, z, P
    K = np.dot(PHT, SI)
    z_new = z + np.dot(K, y)
    I_KH = np.eye(len(z)) - np.dot(K, H)
    P_new = np.dot(np.dot(I_KH, P), I_KH.T) + np.dot(np.dot(K, R), K.T)
    return OK, z_new, P_new


# --------------------------------------------------------------------------- the filter steps


@kernel
def reset(rec: DkfRecord, x0: FloatArray, P0: FloatArray) -> None:
    """Position from x0 (3,), P0 (3 x 3); the velocity is set by the first predict."""
    rec.z[:] = 0.0
    rec.z[0] = x0[0]
    rec.z[2] = x0[1]
    rec.P[:, :] = 0.0
    for i in range(2):
        for j in range(2):
            rec.P[2 * i, 2 * j] = P0[i, j]
    std2 = power(rec.speed_std0, 2.0)
    rec.P[1, 1] = std2
    rec.P[3, 3] = std2
    rec.theta[0] = vehicles.wrap(x0[2])
    rec.theta_var0[0] = P0[2, 2]
    rec.theta_var[0] = P0[2, 2]
    rec.v_prev[0] = 0.0
    rec.has_v_prev[0] = False
    rec.direction[0] = 1.0
    rec.started[0] = False


@kernel
def start_velocity(rec: DkfRecord, v: float) -> None:
    """Velocity v (cos th0, sin th0) with the covariance of (v, th0) mapped linearly."""
    c, s = np.cos(rec.theta[0]), np.sin(rec.theta[0])
    T = np.empty((2, 2))  # d(x_dot, y_dot) / d(v, theta)
    T[0, 0] = c
    T[0, 1] = -v * s
    T[1, 0] = s
    T[1, 1] = v * c
    D = np.zeros((2, 2))
    D[0, 0] = power(rec.speed_std0, 2.0)
    D[1, 1] = rec.theta_var0[0]
    Pv = T @ D @ T.T
    rec.z[1] = v * c
    rec.z[3] = v * s
    for i in (1, 3):
        rec.P[i, :] = 0.0
        rec.P[:, i] = 0.0
    rec.P[1, 1] = Pv[0, 0]
    rec.P[1, 3] = Pv[0, 1]
    rec.P[3, 1] = Pv[1, 0]
    rec.P[3, 3] = Pv[1, 1]
    rec.started[0] = True


@kernel
def heading_step(rec: DkfRecord, omega: float, dt: float) -> None:
    """Heading filter: dead-reckon by omega dt, then fuse the flat heading (eq. 7.44)."""
    theta = vehicles.wrap(rec.theta[0] + omega * dt)
    var = rec.theta_var[0] + rec.heading_var * dt
    vel = np.empty(2)
    vel[0] = rec.z[1]
    vel[1] = rec.z[3]
    direction = rec.direction[0]
    along = direction * (vel[0] * np.cos(theta) + vel[1] * np.sin(theta))
    # Fuse only when moving, and not while the estimate still lags a change of direction.
    if np.hypot(vel[0], vel[1]) >= rec.speed_min and along > 0.0:
        P_vel = np.empty((2, 2))
        P_vel[0, 0] = rec.P[1, 1]
        P_vel[0, 1] = rec.P[1, 3]
        P_vel[1, 0] = rec.P[3, 1]
        P_vel[1, 1] = rec.P[3, 3]
        theta_v, var_v = velocity_heading(vel, P_vel, direction)
        theta, var = fuse_heading(theta, var, theta_v, var_v)
    rec.theta[0] = theta
    rec.theta_var[0] = var


@kernel
def predict(rec: DkfRecord, u: FloatArray, dt: float) -> int:
    """Time update over dt [s] with the applied input u = (v, omega) (2,); status OK."""
    v, omega = u[0], u[1]
    if not rec.started[0]:
        start_velocity(rec, v)
    v_dot = (v - rec.v_prev[0]) / dt if rec.has_v_prev[0] else 0.0
    a = flat_acceleration(v, omega, v_dot, rec.theta[0] + 0.5 * omega * dt)
    F, B, Q = brunovsky_matrices(dt, rec.q)
    z, P = kf_predict(rec.z, rec.P, a, F, B, Q)  # z^- = F z + B a; P^- = F P F' + Q
    rec.z[:] = z
    rec.P[:, :] = P
    rec.v_prev[0] = v
    rec.has_v_prev[0] = True
    if v != 0.0:
        rec.direction[0] = np.sign(v)
    heading_step(rec, omega, dt)
    return OK


@kernel
def update(rec: DkfRecord, z: FloatArray, idx: np.ndarray) -> int:
    """Fuse z (k,) of the states idx (k,) (x = 0, y = 1 only; k may be 0); a status."""
    k = len(idx)
    if k == 0:
        return OK
    for r in range(k):
        if idx[r] != 0 and idx[r] != 1:
            return BAD_CHANNEL
    for r in range(k):
        s = rec.meas_std[idx[r]]
        if not (np.isfinite(s) and s > 0.0):
            return BAD_STD
    R = np.zeros((k, k))
    H = np.zeros((k, 4))
    for r in range(k):
        s = rec.meas_std[idx[r]]
        R[r, r] = s * s  # R = diag(meas_std[idx]^2)
        H[r, 2 * idx[r]] = 1.0  # eq. 7.57's C, rows named by idx
    status, zz, P = kf_update(rec.z, rec.P, z, R, H)
    if status != OK:
        return status
    rec.z[:] = zz
    rec.P[:, :] = P
    return OK


@kernel
def pose(rec: DkfRecord) -> tuple[FloatArray, FloatArray]:
    """The belief's (x, y, theta) (3,) and covariance (3 x 3) (`flat_to_pose`)."""
    return flat_to_pose(rec.z, rec.P, rec.theta[0], rec.theta_var[0], rec.speed_min)


# --------------------------------------------------------------------------- the entries


def _reset_pose(rec: DkfRecord, x0: FloatArray, P0: FloatArray) -> tuple[FloatArray, FloatArray]:
    reset(rec, x0, P0)
    return pose(rec)


def _predict_pose(rec: DkfRecord, u: FloatArray, dt: float) -> tuple[int, FloatArray, FloatArray]:
    status = predict(rec, u, dt)
    x, P = pose(rec)
    return status, x, P


def _update_pose(
    rec: DkfRecord, z: FloatArray, idx: np.ndarray
) -> tuple[int, FloatArray, FloatArray]:
    status = update(rec, z, idx)
    x, P = pose(rec)
    return status, x, P


RESET = entry(_reset_pose)
PREDICT = entry(_predict_pose)
UPDATE = entry(_update_pose)


# --------------------------------------------------------------------------- the object


def _bad_channel(f: DerivativeFreeKF, idx: np.ndarray) -> Exception:
    return _channel_error([f.model.state_names[k] for k in idx])


def _channel_error(measured: Sequence[str]) -> EstimatorError:
    bad = [name for name in measured if name not in MEASURABLE]
    return EstimatorError(
        "derivative-free KF fuses only the flat output (x, y); "
        f"it cannot measure {', '.join(bad)} (use ekf, hinf or ukf)"
    )


def _bad_std(f: DerivativeFreeKF, idx: np.ndarray) -> Exception:
    s = f.meas_std[idx]
    names = f.model.state_names
    bad = [names[i] for i, si in zip(idx, s, strict=True) if not (np.isfinite(si) and si > 0)]
    return EstimatorError(f"meas_std must be finite and > 0 for measured states: {bad}")


def _singular(f: DerivativeFreeKF, idx: np.ndarray) -> Exception:
    return np.linalg.LinAlgError("Singular matrix")


# The one table: a kernel's status code -> the exception the filter raises.
_ERRORS: dict[int, Callable[[DerivativeFreeKF, np.ndarray], Exception]] = {
    BAD_CHANNEL: _bad_channel,
    BAD_STD: _bad_std,
    SINGULAR: _singular,
}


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
      backend: "compiled" (the kernels' numba entries) or "interpreted" (run as written).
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
        backend: Backend = DEFAULT_BACKEND,
    ) -> None:
        if model.state_names[:3] != ("x", "y", "theta") or model.input_names != ("v", "omega"):
            raise EstimatorError(
                "derivative-free KF is written for the kinematic unicycle "
                f"(states x, y, theta; inputs v, omega), not {model.name}"
            )
        if backend not in ("compiled", "interpreted"):
            raise EstimatorError(f"backend must be 'compiled' or 'interpreted', got {backend!r}")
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
        self.backend: Backend = backend
        self.record = record(
            self.q, self.meas_std, self.speed_min, self.heading_var, self.speed_std0
        )
        self._belief = self._make_belief(*pose(self.record))

    def _make_belief(self, x: FloatArray, P: FloatArray) -> Belief:
        rec = self.record
        velocity = np.array([rec.z[1], rec.z[3]]) if rec.started[0] else None
        return Belief(x, P, velocity)

    def error(self, status: int, idx: np.ndarray) -> Exception:
        """The exception of a kernel's refusal `status` at an update of the states idx."""
        return _ERRORS[status](self, np.asarray(idx, dtype=np.int64))

    def _raise(self, status: int, idx: np.ndarray) -> None:
        raise self.error(status, idx)

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        """Position from x0 (3,), P0 (3 x 3); the velocity is set by the first predict."""
        x, P = check_belief_init(x0, P0, 3)
        self._belief = self._make_belief(*RESET.run(self.backend)(self.record, x, P))
        return self._belief

    def predict(self, u: FloatArray, dt: float) -> Belief:
        uu = np.ascontiguousarray(u, dtype=np.float64)
        status, x, P = PREDICT.run(self.backend)(self.record, uu, float(dt))
        if status != OK:
            self._raise(status, np.zeros(0, dtype=np.int64))
        self._belief = self._make_belief(x, P)
        return self._belief

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        i, zz = check_idx(idx, z, 3)
        if i.size == 0:
            return self._belief
        i = i.astype(np.int64)
        status, x, P = UPDATE.run(self.backend)(self.record, np.ascontiguousarray(zz), i)
        if status != OK:
            self._raise(status, i)
        self._belief = self._make_belief(x, P)
        return self._belief

    @property
    def belief(self) -> Belief:
        """The belief of the record as it is now (the loop's stages update the record)."""
        return self._make_belief(*pose(self.record))
