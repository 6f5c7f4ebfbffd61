"""Extended Kalman filter on a paper model (eqs. 7.59-7.64), as kernels (models/kernel.py).

Time update (eq. 7.61): the mean through the nonlinear model (RK4, input held over dt),
the covariance through the first-order transition A = I + dt Jx (eq. 7.63):
  x^- = RK4 of f over dt,  P^- = A P A' + Q,  Q = diag(process_var) dt.
Measurement update (eq. 7.64) with C = I[idx], R = diag(meas_std[idx]^2):
  y = wrap(z - C x^-)  (angle innovations wrapped to [-pi, pi))
  S = C P C' + R,  K = P C' S^-1  (S^-1 as scipy.linalg.inv computes it)
  x = x^- + K y,   P = (I - K C) P (I - K C)' + K R K'  (Joseph form)
This is the arithmetic of filterpy's ExtendedKalmanFilter, which the tests use as the
oracle; the package does not run filterpy.

The filter's parameters and belief live in an `EkfRecord`; `predict` and `update` are the
kernels that advance it in place and return a status code (OK, or a refusal that the
`EKF` object turns into an exception through `ERRORS`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from unimoto.estimators.checks import (
    DEFAULT_PROCESS_VAR,
    angle_mask,
    bad_meas_std,
    check_backend,
    check_belief_init,
    check_idx,
    check_meas_std,
    check_process_var,
    kernel_model,
)
from unimoto.estimators.propagation import (
    meas_noise,
    measured_std_ok,
    process_noise,
    propagate,
    residual,
    selection,
    transition,
    wrap_states,
)
from unimoto.models.base import FloatArray, Model
from unimoto.models.belief import Belief
from unimoto.models.kernel import Backend, entry, kernel
from unimoto.models.linalg import inv_as_scipy

__all__ = [
    "BAD_MEAS_STD",
    "DEFAULT_PROCESS_VAR",
    "EKF",
    "ERRORS",
    "OK",
    "SINGULAR_S",
    "EkfRecord",
    "gain_update",
    "predict",
    "predict_belief",
    "update",
    "update_belief",
]

# Status codes of the kernels.
OK = 0
BAD_MEAS_STD = 1  # a measured state's meas_std is not finite and > 0
SINGULAR_S = 2  # the innovation covariance S = C P C' + R is singular


class EkfRecord(NamedTuple):
    """An EKF's parameters and belief (the arrays x and P are updated in place).

    code, prm: the model's kernel code and parameters (N_PRM,) (models/vehicles.py).
    angles: (n,) bool, True for the angle states.
    process_var: (n,) process-noise intensity per second ([unit]^2 / s).
    meas_std: (n,) measurement noise std per state (used where measured).
    max_step: the largest RK4 step of the mean propagation [s].
    x: (n,) the mean; P: (n x n) its covariance.
    """

    code: int
    prm: FloatArray
    angles: np.ndarray
    process_var: FloatArray
    meas_std: FloatArray
    max_step: float
    x: FloatArray
    P: FloatArray


# --------------------------------------------------------------------------- the algorithm


@kernel
def predict_belief(
    code: int,
    prm: FloatArray,
    angles: np.ndarray,
    x: FloatArray,
    P: FloatArray,
    u: FloatArray,
    dt: float,
    Q: FloatArray,
    max_step: float,
) -> tuple[FloatArray, FloatArray]:
    """Time update (eq. 7.61): (x^- (n,), P^- (n x n)) from x (n,), P, u (m,) over dt [s].

    A = I + dt Jx at (x, u) (eq. 7.63); x^- by RK4 in steps of at most max_step, wrapped.
    """
    A = transition(code, prm, x, u, dt)
    x_minus = wrap_states(propagate(code, prm, x, u, dt, max_step), angles)
    P_minus = (A @ P) @ A.T + Q  # P^- = A P A' + Q (filterpy: dot(F, P).dot(F.T) + Q)
    return x_minus, P_minus


@kernel
def gain_update(
    x: FloatArray, P: FloatArray, y: FloatArray, C: FloatArray, R: FloatArray
) -> tuple[int, FloatArray, FloatArray]:
    """Kalman measurement update of x (n,), P (n x n) with the innovation y (k,), output
    matrix C (k x n) and noise R (k x k): (status, x, P), status SINGULAR_S when S is."""
    n = len(x)
    PHT = P @ C.T  # P C'
    S = C @ PHT + R  # S = C P C' + R
    info, SI = inv_as_scipy(S)  # filterpy: scipy.linalg.inv(S)
    if info != 0:
        return SINGULAR_S, x, P
    K = PHT @ SI  # K = P C' S^-1
    x_new = x + K @ y  # x = x^- + K y
    I_KH = np.eye(n) - K @ C
    P_new = (I_KH @ P) @ I_KH.T + (K @ R) @ K.T  # Joseph form
    return OK, x_new, P_new


@kernel
def update_belief(
    angles: np.ndarray, x: FloatArray, P: FloatArray, z: FloatArray, idx: np.ndarray, R: FloatArray
) -> tuple[int, FloatArray, FloatArray]:
    """Measurement update (eq. 7.64) of x (n,), P with z (k,) of the states idx (k,), noise
    R (k x k): C = I[idx], the wrapped innovation; (status, x wrapped, P)."""
    C = selection(idx, len(x))
    y = residual(z, x[idx], angles[idx])
    status, x_new, P_new = gain_update(x, P, y, C, R)
    if status != OK:
        return status, x, P
    return OK, wrap_states(x_new, angles), P_new


@kernel
def predict(rec: EkfRecord, u: FloatArray, dt: float) -> int:
    """The record's belief over dt [s] with u (m,) held (eq. 7.61), in place; OK."""
    Q = process_noise(rec.process_var, dt)
    x, P = predict_belief(rec.code, rec.prm, rec.angles, rec.x, rec.P, u, dt, Q, rec.max_step)
    rec.x[:] = x
    rec.P[:, :] = P
    return OK


@kernel
def update(rec: EkfRecord, z: FloatArray, idx: np.ndarray) -> int:
    """Fuse z (k,) of the distinct states idx (k,) into the record's belief (eq. 7.64), in
    place; OK, or BAD_MEAS_STD / SINGULAR_S (the belief unchanged). No-op for k = 0."""
    if len(idx) == 0:
        return OK
    if not measured_std_ok(rec.meas_std, idx):
        return BAD_MEAS_STD
    R = meas_noise(rec.meas_std, idx)
    status, x, P = update_belief(rec.angles, rec.x, rec.P, z, idx, R)
    if status != OK:
        return status
    rec.x[:] = x
    rec.P[:, :] = P
    return OK


PREDICT = entry(predict)
UPDATE = entry(update)


# --------------------------------------------------------------------------- the object


def _singular_s(ekf: EKF, idx: np.ndarray) -> Exception:
    return np.linalg.LinAlgError("singular matrix")  # what scipy.linalg.inv raised


# The exception of each refusal code of the kernels (one table).
ERRORS: dict[int, Callable[[EKF, np.ndarray], Exception]] = {
    BAD_MEAS_STD: lambda ekf, idx: bad_meas_std(ekf.meas_std, idx, ekf.model.state_names),
    SINGULAR_S: _singular_s,
}


class EKF:
    """Extended Kalman filter on `model` (Estimator protocol).

    Keyword-only:
      model: a built-in paper model (unicycle n = 3, car, motorcycle n = 7).
      meas_std: (n,) measurement noise std per state, in the state's unit; only the
        entries of measured states are used, R = diag(meas_std[idx]^2).
      process_var: float or (n,): Q diagonal per second ([unit]^2/s); Q = diag * dt.
      max_step: largest RK4 step of the mean propagation [s].
      backend: "compiled" (the kernels compiled by numba) or "interpreted" (as written).
    """

    model: Model
    backend: Backend
    record: EkfRecord

    def __init__(
        self,
        *,
        model: Model,
        meas_std: Sequence[float] | FloatArray,
        process_var: float | Sequence[float] | FloatArray = DEFAULT_PROCESS_VAR,
        max_step: float = 0.01,
        backend: Backend = "compiled",
    ) -> None:
        code, prm = kernel_model(model, "the EKF")
        n = model.n
        self.model = model
        self.backend = check_backend(backend)
        self.record = EkfRecord(
            code=code,
            prm=prm,
            angles=angle_mask(model),
            process_var=check_process_var(process_var, n),
            meas_std=check_meas_std(meas_std, n),
            max_step=float(max_step),
            x=np.zeros(n),
            P=np.eye(n),
        )

    @property
    def meas_std(self) -> FloatArray:
        """(n,) measurement noise std per state."""
        return self.record.meas_std

    @property
    def process_var(self) -> FloatArray:
        """(n,) process-noise intensity per second."""
        return self.record.process_var

    @property
    def max_step(self) -> float:
        """The largest RK4 step of the mean propagation [s]."""
        return self.record.max_step

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        x, P = check_belief_init(x0, P0, self.model.n)
        self.record.x[:] = wrap_states(x, self.record.angles)
        self.record.P[:, :] = P
        return self.belief

    def predict(self, u: FloatArray, dt: float) -> Belief:
        PREDICT.run(self.backend)(self.record, np.ascontiguousarray(u, dtype=np.float64), float(dt))
        return self.belief

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        i, zz = check_idx(idx, z, self.model.n)
        status = UPDATE.run(self.backend)(self.record, zz, i)
        if status != OK:
            raise ERRORS[status](self, i)
        return self.belief

    @property
    def belief(self) -> Belief:
        return Belief(self.record.x.copy(), self.record.P.copy())

    def error(self, status: int, idx: np.ndarray) -> Exception:
        """The exception of a kernel's refusal `status` at an update of the states idx."""
        return ERRORS[status](self, np.asarray(idx, dtype=np.int64))
