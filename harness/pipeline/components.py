"""The built-in controllers and filters as the pipeline's stages call them.

Each built-in component keeps its parameters and state in a record (a NamedTuple); the
stages call its kernels through these generic functions (models/kernel.py `generic`), by the
record's type:

  filter_update(f, z (k,), idx (k,) int64) -> (code, figure)   the measurement update
  filter_predict(f, u (m,), dt) -> (code, figure)              the time update
  filter_velocity(f, out (2,)) -> bool                         a velocity of the belief
  control(c, k, x (n,), vel (2,), have_vel, log) -> (code, figure, figure2)
      the input u into log.u[k] and the step's diagnostics into log's rows

`records(setup)` makes the records of a built setup (None for a plugin).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from unimoto.controllers.compiled import flatness, hinf
from unimoto.estimators.compiled import ekf, hinf_kf
from unimoto.harness.pipeline import codes
from unimoto.harness.pipeline.log import Log
from unimoto.models.base import FloatArray
from unimoto.models.kernel import generic, kernel

filter_update = generic("filter_update", 3)
filter_predict = generic("filter_predict", 3)
filter_velocity = generic("filter_velocity", 2)
control = generic("control", 6)


# ------------------------------------------------------------------ filters


class NoFilter(NamedTuple):
    """No estimator: the controller acts on the true state."""

    x: FloatArray
    P: FloatArray


class EkfRecord(NamedTuple):
    """The EKF (estimators/ekf.py): the model's code, parameters and angle flags, the belief
    x (n,), P (n x n) (in place), meas_std (n,), the process noise Q of one control period,
    the largest RK4 step [s]."""

    code: int
    prm: FloatArray
    mask: np.ndarray
    x: FloatArray
    P: FloatArray
    meas_std: FloatArray
    Q: FloatArray
    max_step: float


class HinfKfRecord(NamedTuple):
    """The H-infinity Kalman filter (estimators/hinf_kf.py): the EKF's fields and theta, W."""

    code: int
    prm: FloatArray
    mask: np.ndarray
    x: FloatArray
    P: FloatArray
    meas_std: FloatArray
    Q: FloatArray
    max_step: float
    theta: float
    W: FloatArray


@kernel
def _noise(meas_std: FloatArray, idx: np.ndarray) -> FloatArray:
    """R = diag(meas_std[idx]^2)."""
    R = np.zeros((len(idx), len(idx)))
    for a in range(len(idx)):
        s = meas_std[idx[a]]
        R[a, a] = s * s
    return R


@filter_update.register(NoFilter)
def _none_update(f: NoFilter, z: FloatArray, idx: np.ndarray) -> tuple[int, float]:
    return codes.GO, 0.0


@filter_predict.register(NoFilter)
def _none_predict(f: NoFilter, u: FloatArray, dt: float) -> tuple[int, float]:
    return codes.GO, 0.0


@filter_velocity.register(NoFilter)
def _none_velocity(f: NoFilter, out: FloatArray) -> bool:
    return False


@filter_update.register(EkfRecord)
def _ekf_update(f: EkfRecord, z: FloatArray, idx: np.ndarray) -> tuple[int, float]:
    if len(idx):
        x, P = ekf.update(f.mask, f.x, f.P, z, idx, _noise(f.meas_std, idx))
        f.x[:] = x
        f.P[:, :] = P
    return codes.GO, 0.0


@filter_predict.register(EkfRecord)
def _ekf_predict(f: EkfRecord, u: FloatArray, dt: float) -> tuple[int, float]:
    x, P = ekf.predict(f.code, f.prm, f.mask, f.x, f.P, u, dt, f.Q, f.max_step)
    f.x[:] = x
    f.P[:, :] = P
    return codes.GO, 0.0


@filter_velocity.register(EkfRecord)
def _ekf_velocity(f: EkfRecord, out: FloatArray) -> bool:
    return False


@filter_update.register(HinfKfRecord)
def _hkf_update(f: HinfKfRecord, z: FloatArray, idx: np.ndarray) -> tuple[int, float]:
    if len(idx):
        ok, x, P = hinf_kf.update(f.mask, f.x, f.P, z, idx, _noise(f.meas_std, idx), f.theta, f.W)
        if not ok:
            return codes.FILTER, 0.0
        f.x[:] = x
        f.P[:, :] = P
    return codes.GO, 0.0


@filter_predict.register(HinfKfRecord)
def _hkf_predict(f: HinfKfRecord, u: FloatArray, dt: float) -> tuple[int, float]:
    x, P = hinf_kf.predict(f.code, f.prm, f.mask, f.x, f.P, u, dt, f.Q, f.max_step)
    f.x[:] = x
    f.P[:, :] = P
    return codes.GO, 0.0


@filter_velocity.register(HinfKfRecord)
def _hkf_velocity(f: HinfKfRecord, out: FloatArray) -> bool:
    return False


# ------------------------------------------------------------------ controllers


class HinfRecord(NamedTuple):
    """The H-infinity / LQR controller (controllers/hinf.py)."""

    code: int
    prm: FloatArray
    angles: np.ndarray
    feedforward: bool
    Q: FloatArray
    r: float
    rho: float
    policy: int
    rho_margin: float
    u_min: FloatArray
    u_max: FloatArray
    rules: int
    u_prev: FloatArray
    P: FloatArray
    have_P: np.ndarray
    rho_P: FloatArray


class FlatnessRecord(NamedTuple):
    """The flatness controller (controllers/flatness.py): gains, period, guard, xi (1,),
    the singular steps counted (1,)."""

    kp: float
    kd: float
    dt: float
    xi_min: float
    xi: FloatArray
    singular_events: np.ndarray


class FeedforwardRecord(NamedTuple):
    """controller.kind none: no feedback; the input is the reference's feedforward u*."""

    unused: int


class BeliefRecord(NamedTuple):
    """A plugin estimator's belief as the control stage reads a filter's: x, P, its
    velocity (2,) and whether it has one (1,)."""

    x: FloatArray
    P: FloatArray
    vel: FloatArray
    have_vel: np.ndarray


@filter_velocity.register(BeliefRecord)
def _belief_velocity(f: BeliefRecord, out: FloatArray) -> bool:
    if f.have_vel[0]:
        out[0], out[1] = f.vel[0], f.vel[1]
    return bool(f.have_vel[0])


@control.register(FeedforwardRecord)
def _feedforward_control(
    c: FeedforwardRecord, k: int, x: FloatArray, vel: FloatArray, have_vel: bool, log: Log
) -> tuple[int, float, float]:
    log.u[k] = log.u_ref[k]
    return codes.GO, 0.0, 0.0


@control.register(HinfRecord)
def _hinf_control(
    c: HinfRecord, k: int, x: FloatArray, vel: FloatArray, have_vel: bool, log: Log
) -> tuple[int, float, float]:
    outcome, u, P, rho_i, ok_rho, A, B = hinf.step(
        c.code, c.prm, c.angles, x, c.u_prev, log.x_ref[k], log.u_ff[k], c.feedforward, c.Q,
        c.r, c.rho, c.policy, c.rho_margin, c.have_P[0], c.P, c.rho_P[0], c.u_min, c.u_max,
        c.rules,
    )  # fmt: skip
    if outcome != hinf.DONE:
        return codes.CONTROLLER, float(outcome), 0.0
    log.rho_used[k] = rho_i
    log.feasible[k] = ok_rho
    if log.P_ctrl.shape[0]:
        log.P_ctrl[k] = P
        log.A_lin[k] = A
        log.B_lin[k] = B
    log.u[k] = u
    c.P[:, :] = P
    c.have_P[0] = True
    c.rho_P[0] = rho_i
    c.u_prev[:] = u
    return codes.GO, 0.0, 0.0


@control.register(FlatnessRecord)
def _flatness_control(
    c: FlatnessRecord, k: int, x: FloatArray, vel: FloatArray, have_vel: bool, log: Log
) -> tuple[int, float, float]:
    fl = log.flat[k]
    v, omega, xi_next, singular = flatness.step(
        x, vel, have_vel, fl[0:2].copy(), fl[2:4].copy(), fl[4:6].copy(), c.xi[0], c.kp,
        c.kd, c.dt, c.xi_min,
    )  # fmt: skip
    c.xi[0] = xi_next
    c.singular_events[0] += 1 if singular else 0
    log.singular[k] = singular
    log.u[k, 0] = v
    log.u[k, 1] = omega
    return codes.GO, 0.0, 0.0

