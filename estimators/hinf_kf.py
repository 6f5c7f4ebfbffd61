"""The H-infinity Kalman filter of Sect. 7.4.6 (eqs. 7.115-7.116), extended form, as
kernels (models/kernel.py).

Measurement update (7.115):
  D = [I - theta W P^- + C' R^-1 C P^-]^-1
  K = P^- D C' R^-1
  x = x^- + K (y - C x^-)
Time update (7.116):
  x^-(k+1) = the nonlinear model over dt from x(k)   (A x + B u in the linear case)
  P^-(k+1) = A P^- D A' + Q,  A = I + dt Jx at the estimate.

P^- D = [P^-^-1 - theta W + C' R^-1 C]^-1 is kept as the posterior covariance P, so the
time update reads P^-(k+1) = A P A' + Q. theta = 0 gives the standard Kalman filter.
theta > 0 needs P^-^-1 - theta W + C' R^-1 C positive definite; otherwise the kernel
returns a refusal code, which the `HInfinityKF` object turns into EstimatorError
(`ERRORS`). Solves and inverses are LAPACK's dgesv by address (models/linalg.py), as
numpy's solve and inv are, on both backends. filterpy's HInfinityFilter is not used (see
docs/mathematics.md).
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
from unimoto.models.errors import EstimatorError
from unimoto.models.kernel import Backend, entry, kernel
from unimoto.models.linalg import gesv

__all__ = [
    "ERRORS",
    "HInfinityKF",
    "HinfKfRecord",
    "admissible",
    "condition",
    "covariance_predict",
    "gain_update",
    "hinf_condition",
    "hinf_predict",
    "hinf_update",
    "predict",
    "predict_belief",
    "update",
    "update_belief",
]

# Status codes of the kernels.
OK = 0
BAD_MEAS_STD = 1  # a measured state's meas_std is not finite and > 0
THETA_AT_RUN_TIME = 2  # inv(P^-) - theta W + C' inv(R) C not positive definite at an update
THETA_AT_P0 = 3  # ... at the initial covariance, every state measured (`admissible`)
SINGULAR_D = 4  # D of eq. 7.115 is singular
SINGULAR_MATRIX = 5  # P^- (theta > 0) or R is singular: numpy's LinAlgError of old


class HinfKfRecord(NamedTuple):
    """An H-infinity KF's parameters and belief (x, P and smallest updated in place).

    code, prm, angles, process_var, meas_std, max_step: as `ekf.EkfRecord`.
    theta: the H-infinity level (>= 0; 0 = the Kalman filter).
    W: (n x n) symmetric positive semidefinite weight of the estimation error.
    x: (n,) the mean; P: (n x n) the posterior covariance P^- D.
    smallest: (1,) the smallest eigenvalue of inv(P^-) - theta W + C' inv(R) C at the last
      check (theta > 0): what a refusal reports.
    """

    code: int
    prm: FloatArray
    angles: np.ndarray
    process_var: FloatArray
    meas_std: FloatArray
    max_step: float
    theta: float
    W: FloatArray
    x: FloatArray
    P: FloatArray
    smallest: FloatArray


# --------------------------------------------------------------------------- the algorithm


@kernel
def condition(
    P_minus: FloatArray, C: FloatArray, R: FloatArray, theta: float, W: FloatArray
) -> tuple[int, float]:
    """(status, smallest eigenvalue of P^-^-1 - theta W + C' R^-1 C), which must be > 0
    (eq. 7.116 text); status SINGULAR_MATRIX when P^- or R is singular."""
    n = P_minus.shape[0]
    info, P_inv = gesv(P_minus, np.eye(n))  # numpy's inv: dgesv with the identity
    if info != 0:
        return SINGULAR_MATRIX, np.nan
    info_m = P_inv - theta * W
    if C.shape[0]:
        info_r, Rinv_C = gesv(R, C)  # R^-1 C
        if info_r != 0:
            return SINGULAR_MATRIX, np.nan
        info_m = info_m + C.T @ Rinv_C
    return OK, np.linalg.eigvalsh(0.5 * (info_m + info_m.T))[0]


@kernel
def gain_update(
    x_minus: FloatArray,
    P_minus: FloatArray,
    y: FloatArray,
    C: FloatArray,
    R: FloatArray,
    theta: float,
    W: FloatArray,
) -> tuple[int, float, FloatArray, FloatArray]:
    """Measurement update, eq. 7.115, with the innovation y (k,) (= z - C x^-, angles
    wrapped by the caller).

    x_minus (n,), P_minus (n x n), C (k x n), R (k x k), W (n x n) -> (status, smallest,
    x (n,), P = P^- D (n x n)); status THETA_AT_RUN_TIME when theta > 0 and
    P^-^-1 - theta W + C'R^-1 C is not positive definite (smallest: its smallest
    eigenvalue, nan when theta = 0), SINGULAR_D or SINGULAR_MATRIX (x, P unchanged).
    """
    n = len(x_minus)
    smallest = np.nan
    if theta != 0.0:
        status, smallest = condition(P_minus, C, R, theta, W)
        if status != OK:
            return status, smallest, x_minus, P_minus
        if not smallest > 0.0:
            return THETA_AT_RUN_TIME, smallest, x_minus, P_minus
    if C.shape[0]:
        info_r, Rinv_C = gesv(R, C)  # R^-1 C (k x n)
        if info_r != 0:
            return SINGULAR_MATRIX, smallest, x_minus, P_minus
    else:
        Rinv_C = np.zeros((0, n))
    M = np.eye(n) - (theta * W) @ P_minus + (C.T @ Rinv_C) @ P_minus
    info_m, D = gesv(M, np.eye(n))  # D, eq. 7.115 (numpy's inv: dgesv with the identity)
    if info_m != 0:
        return SINGULAR_D, smallest, x_minus, P_minus
    K = (P_minus @ D) @ Rinv_C.T  # K = P^- D C' R^-1 (R symmetric), eq. 7.115
    x = x_minus + K @ y  # x = x^- + K (y - C x^-), eq. 7.115
    PD = P_minus @ D
    return OK, smallest, x, 0.5 * (PD + PD.T)


@kernel
def covariance_predict(P: FloatArray, A: FloatArray, Q: FloatArray) -> FloatArray:
    """Covariance time update, eq. 7.116: P^-(k+1) = A (P^- D) A' + Q (symmetrized), with
    P = P^- D (n x n), A (n x n), Q (n x n)."""
    Pn = (A @ P) @ A.T + Q
    return 0.5 * (Pn + Pn.T)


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
    """Time update (eq. 7.116): (x^-(k+1) (n,), P^-(k+1)) from x (n,), P = P^- D, u (m,)
    over dt [s]; A(k) = I + dt Jx at the estimate, the mean by RK4, wrapped."""
    A = transition(code, prm, x, u, dt)
    Pn = covariance_predict(P, A, Q)
    return wrap_states(propagate(code, prm, x, u, dt, max_step), angles), Pn


@kernel
def update_belief(
    angles: np.ndarray,
    x: FloatArray,
    P: FloatArray,
    z: FloatArray,
    idx: np.ndarray,
    R: FloatArray,
    theta: float,
    W: FloatArray,
) -> tuple[int, float, FloatArray, FloatArray]:
    """Eq. 7.115 with C = I[idx] and the wrapped innovation of z (k,) (idx (k,), R (k x k)):
    (status, smallest, x wrapped, P) as `gain_update`."""
    C = selection(idx, len(x))
    y = residual(z, x[idx], angles[idx])
    status, smallest, x_new, P_new = gain_update(x, P, y, C, R, theta, W)
    if status != OK:
        return status, smallest, x, P
    return OK, smallest, wrap_states(x_new, angles), P_new


@kernel
def predict(rec: HinfKfRecord, u: FloatArray, dt: float) -> int:
    """The record's belief over dt [s] with u (m,) held (eq. 7.116), in place; OK."""
    Q = process_noise(rec.process_var, dt)
    x, P = predict_belief(rec.code, rec.prm, rec.angles, rec.x, rec.P, u, dt, Q, rec.max_step)
    rec.x[:] = x
    rec.P[:, :] = P
    return OK


@kernel
def update(rec: HinfKfRecord, z: FloatArray, idx: np.ndarray) -> int:
    """Fuse z (k,) of the distinct states idx (k,) into the record's belief (eq. 7.115), in
    place; OK or a refusal code (the belief unchanged). No-op for k = 0."""
    if len(idx) == 0:
        return OK
    if not measured_std_ok(rec.meas_std, idx):
        return BAD_MEAS_STD
    R = meas_noise(rec.meas_std, idx)
    status, smallest, x, P = update_belief(rec.angles, rec.x, rec.P, z, idx, R, rec.theta, rec.W)
    rec.smallest[0] = smallest
    if status != OK:
        return status
    rec.x[:] = x
    rec.P[:, :] = P
    return OK


@kernel
def admissible(rec: HinfKfRecord, P0: FloatArray) -> int:
    """Whether the record's theta is admissible at the first prior P0 (n x n) with every
    state of a finite, positive meas_std measured (the most the measurements can add): OK,
    THETA_AT_P0 (smallest eigenvalue in rec.smallest) or SINGULAR_MATRIX."""
    if not rec.theta > 0.0:
        return OK
    n = len(rec.x)
    k = 0
    for i in range(n):
        if np.isfinite(rec.meas_std[i]) and rec.meas_std[i] > 0.0:
            k += 1
    idx = np.empty(k, dtype=np.int64)
    k = 0
    for i in range(n):
        if np.isfinite(rec.meas_std[i]) and rec.meas_std[i] > 0.0:
            idx[k] = i
            k += 1
    status, smallest = condition(
        P0, selection(idx, n), meas_noise(rec.meas_std, idx), rec.theta, rec.W
    )
    rec.smallest[0] = smallest
    if status != OK:
        return status
    return OK if smallest > 0.0 else THETA_AT_P0


PREDICT = entry(predict)
UPDATE = entry(update)


# --------------------------------------------------------------------------- the errors


def refuse_theta(theta: float, smallest: float, where: str) -> EstimatorError:
    return EstimatorError(
        f"H-infinity Kalman filter: theta={theta:g} is too large ({where}): "
        f"inv(P^-) - theta W + C' inv(R) C is not positive definite "
        f"(smallest eigenvalue {smallest:.3g}); lower theta"
    )


_SINGULAR_D = (
    "H-infinity Kalman filter: D of eq. 7.115 is singular (the covariance P^- has "
    "run off: the estimate has diverged)"
)

# The exception of each refusal code, from (theta, smallest, meas_std, idx, state names).
ERRORS: dict[int, Callable[[float, float, FloatArray, np.ndarray, Sequence[str]], Exception]] = {
    BAD_MEAS_STD: lambda th, sm, std, idx, names: bad_meas_std(std, idx, names),
    THETA_AT_RUN_TIME: lambda th, sm, std, idx, names: refuse_theta(th, sm, "at run time"),
    THETA_AT_P0: lambda th, sm, std, idx, names: refuse_theta(
        th, sm, "at the initial covariance P0"
    ),
    SINGULAR_D: lambda th, sm, std, idx, names: EstimatorError(_SINGULAR_D),
    SINGULAR_MATRIX: lambda th, sm, std, idx, names: np.linalg.LinAlgError("Singular matrix"),
}


def _error(status: int, theta: float, smallest: float) -> Exception:
    """The exception of a refusal of the functional API (no measured states named)."""
    return ERRORS[status](theta, smallest, np.zeros(0), np.zeros(0, dtype=np.int64), ())


# --------------------------------------------------------------------------- functional API


def hinf_condition(
    P_minus: FloatArray, C: FloatArray, R: FloatArray, theta: float, W: FloatArray
) -> float:
    """Smallest eigenvalue of P^-^-1 - theta W + C' R^-1 C (must be > 0, eq. 7.116 text);
    `condition`, run as written. LinAlgError when P^- or R is singular."""
    status, smallest = condition(_f64(P_minus), _f64(C), _f64(R), float(theta), _f64(W))
    if status != OK:
        raise _error(status, theta, smallest)
    return float(smallest)


def hinf_update(
    x_minus: FloatArray,
    P_minus: FloatArray,
    z: FloatArray,
    C: FloatArray,
    R: FloatArray,
    theta: float,
    W: FloatArray,
    *,
    innovation: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Measurement update, eq. 7.115 (`gain_update`, run as written).

    x_minus (n,), P_minus (n x n), z (k,), C (k x n), R (k x k), W (n x n)
    -> (x (n,), P = P^- D (n x n)). `innovation` (k,) replaces z - C x^- when given
    (the caller's wrapped angle residual). Raises EstimatorError when theta > 0 and
    P^-^-1 - theta W + C'R^-1 C is not positive definite, or when D is singular.
    """
    x_minus, C = _f64(x_minus), _f64(C)
    y = _f64(z) - C @ x_minus if innovation is None else _f64(innovation)
    status, smallest, x, P = gain_update(
        x_minus, _f64(P_minus), y, C, _f64(R), float(theta), _f64(W)
    )
    if status != OK:
        raise _error(status, theta, smallest)
    return x, P


def hinf_predict(P: FloatArray, A: FloatArray, Q: FloatArray) -> FloatArray:
    """Covariance time update, eq. 7.116 (`covariance_predict`, run as written)."""
    return covariance_predict(_f64(P), _f64(A), _f64(Q))


def _f64(a: FloatArray) -> FloatArray:
    return np.ascontiguousarray(a, dtype=np.float64)


# --------------------------------------------------------------------------- the object


class HInfinityKF:
    """Extended H-infinity Kalman filter on `model` (Estimator protocol), eqs. 7.115-7.116.

    Keyword-only:
      model, meas_std (n,), process_var (float or (n,), Q diagonal per second),
      max_step, backend: as for `estimators.ekf.EKF`.
      theta: the H-infinity level (>= 0; 0 = the Kalman filter).
      W: (n x n) symmetric positive semidefinite weight of the estimation error (default I).
    """

    model: Model
    backend: Backend
    record: HinfKfRecord

    def __init__(
        self,
        *,
        model: Model,
        meas_std: Sequence[float] | FloatArray,
        process_var: float | Sequence[float] | FloatArray = DEFAULT_PROCESS_VAR,
        theta: float = 0.0,
        W: FloatArray | None = None,
        max_step: float = 0.01,
        backend: Backend = "compiled",
    ) -> None:
        n = model.n
        code, prm = kernel_model(model, "the H-infinity Kalman filter")
        self.model = model
        meas = check_meas_std(meas_std, n)
        pv = check_process_var(process_var, n)
        th = float(theta)
        if not (np.isfinite(th) and th >= 0.0):
            raise EstimatorError(
                f"H-infinity Kalman filter: theta={theta!r} must be finite and >= 0"
            )
        Wm = np.eye(n) if W is None else np.array(W, dtype=np.float64)
        if Wm.shape != (n, n) or not np.allclose(Wm, Wm.T):
            raise EstimatorError(f"H-infinity Kalman filter: W must be symmetric {n}x{n}")
        if np.linalg.eigvalsh(Wm)[0] < -1e-12:
            raise EstimatorError("H-infinity Kalman filter: W must be positive semidefinite")
        self.backend = check_backend(backend)
        self.record = HinfKfRecord(
            code=code,
            prm=prm,
            angles=angle_mask(model),
            process_var=pv,
            meas_std=meas,
            max_step=float(max_step),
            theta=th,
            W=np.ascontiguousarray(Wm),
            x=np.zeros(n),
            P=np.eye(n),
            smallest=np.full(1, np.nan),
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

    @property
    def theta(self) -> float:
        """The H-infinity level."""
        return self.record.theta

    @property
    def W(self) -> FloatArray:
        """(n x n) weight of the estimation error."""
        return self.record.W

    def error(self, status: int, idx: np.ndarray) -> Exception:
        """The exception of a kernel's refusal `status` at an update of the states idx."""
        rec = self.record
        smallest = float(rec.smallest[0])
        return ERRORS[status](rec.theta, smallest, rec.meas_std, idx, self.model.state_names)

    def _raise(self, status: int, idx: np.ndarray) -> None:
        raise self.error(status, idx)

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        """Start from x0 (n,), P0 (n x n); refuse a theta that fails already at P0.

        The check (`admissible`, run as written: once per reset) uses P0 as the first prior
        with every state measured at meas_std (the most the measurements can add), so a
        refusal here means no sensor set can work.
        """
        x, P = check_belief_init(x0, P0, self.model.n)
        status = admissible(self.record, P)
        if status != OK:
            self._raise(status, np.zeros(0, dtype=np.int64))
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
            self._raise(status, i)
        return self.belief

    @property
    def belief(self) -> Belief:
        return Belief(self.record.x.copy(), self.record.P.copy())
