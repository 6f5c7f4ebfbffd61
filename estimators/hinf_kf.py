"""The H-infinity Kalman filter of Sect. 7.4.6 (eqs. 7.115-7.116), extended form.

Measurement update (7.115):
  D = [I - theta W P^- + C' R^-1 C P^-]^-1
  K = P^- D C' R^-1
  x = x^- + K (y - C x^-)
Time update (7.116):
  x^-(k+1) = the nonlinear model over dt from x(k)   (A x + B u in the linear case)
  P^-(k+1) = A P^- D A' + Q,  A = I + dt Jx at the estimate.

P^- D = [P^-^-1 - theta W + C' R^-1 C]^-1 is kept as the posterior covariance P, so the
time update reads P^-(k+1) = A P A' + Q. theta = 0 gives the standard Kalman filter.
theta > 0 needs P^-^-1 - theta W + C' R^-1 C positive definite; otherwise the filter
refuses with EstimatorError. filterpy's HInfinityFilter is not used (see docs/mathematics.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unimoto.estimators.ekf import (
    DEFAULT_PROCESS_VAR,
    angle_mask,
    check_belief_init,
    check_idx,
    check_meas_std,
    check_process_var,
    meas_noise,
    process_noise,
    propagate,
    residual,
    selection_matrix,
    transition,
    wrap_states,
)
from unimoto.models.base import FloatArray, Model
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError


def _symmetric(P: FloatArray) -> FloatArray:
    return 0.5 * (P + P.T)


def hinf_condition(
    P_minus: FloatArray, C: FloatArray, R: FloatArray, theta: float, W: FloatArray
) -> float:
    """Smallest eigenvalue of P^-^-1 - theta W + C' R^-1 C (must be > 0, eq. 7.116 text)."""
    info = np.linalg.inv(P_minus) - theta * W
    if C.shape[0]:
        info = info + C.T @ np.linalg.solve(R, C)
    return float(np.linalg.eigvalsh(_symmetric(info))[0])


def refuse_theta(theta: float, smallest: float, where: str) -> EstimatorError:
    return EstimatorError(
        f"H-infinity Kalman filter: theta={theta:g} is too large ({where}): "
        f"inv(P^-) - theta W + C' inv(R) C is not positive definite "
        f"(smallest eigenvalue {smallest:.3g}); lower theta"
    )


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
    """Measurement update, eq. 7.115.

    x_minus (n,), P_minus (n x n), z (k,), C (k x n), R (k x k), W (n x n)
    -> (x (n,), P = P^- D (n x n)). `innovation` (k,) replaces z - C x^- when given
    (the caller's wrapped angle residual). Raises EstimatorError when theta > 0 and
    P^-^-1 - theta W + C'R^-1 C is not positive definite, or when D is singular.
    """
    n = len(x_minus)
    if theta != 0.0:
        smallest = hinf_condition(P_minus, C, R, theta, W)
        if not smallest > 0.0:
            raise refuse_theta(theta, smallest, "at run time")
    Rinv_C = np.linalg.solve(R, C)  # R^-1 C (k x n)
    try:  # D, eq. 7.115
        D = np.linalg.inv(np.eye(n) - theta * W @ P_minus + C.T @ Rinv_C @ P_minus)
    except np.linalg.LinAlgError:
        raise EstimatorError(
            "H-infinity Kalman filter: D of eq. 7.115 is singular (the covariance P^- has "
            "run off: the estimate has diverged)"
        ) from None
    K = P_minus @ D @ Rinv_C.T  # K = P^- D C' R^-1 (R symmetric), eq. 7.115
    y = z - C @ x_minus if innovation is None else innovation
    x = x_minus + K @ y  # x = x^- + K (y - C x^-), eq. 7.115
    return x, _symmetric(P_minus @ D)


def hinf_predict(P: FloatArray, A: FloatArray, Q: FloatArray) -> FloatArray:
    """Covariance time update, eq. 7.116: P^-(k+1) = A (P^- D) A' + Q, with P = P^- D."""
    return _symmetric(A @ P @ A.T + Q)


class HInfinityKF:
    """Extended H-infinity Kalman filter on `model` (Estimator protocol), eqs. 7.115-7.116.

    Keyword-only:
      model, meas_std (n,), process_var (float or (n,), Q diagonal per second),
      max_step: as for `estimators.ekf.EKF`.
      theta: the H-infinity level (>= 0; 0 = the Kalman filter).
      W: (n x n) symmetric positive semidefinite weight of the estimation error (default I).
    """

    def __init__(
        self,
        *,
        model: Model,
        meas_std: Sequence[float] | FloatArray,
        process_var: float | Sequence[float] | FloatArray = DEFAULT_PROCESS_VAR,
        theta: float = 0.0,
        W: FloatArray | None = None,
        max_step: float = 0.01,
    ) -> None:
        n = model.n
        self.model = model
        self.meas_std = check_meas_std(meas_std, n)
        self.process_var = check_process_var(process_var, n)
        self.max_step = float(max_step)
        self.theta = float(theta)
        if not (np.isfinite(self.theta) and self.theta >= 0.0):
            raise EstimatorError(
                f"H-infinity Kalman filter: theta={theta!r} must be finite and >= 0"
            )
        self.W = np.eye(n) if W is None else np.array(W, dtype=np.float64)
        if self.W.shape != (n, n) or not np.allclose(self.W, self.W.T):
            raise EstimatorError(f"H-infinity Kalman filter: W must be symmetric {n}x{n}")
        if np.linalg.eigvalsh(self.W)[0] < -1e-12:
            raise EstimatorError("H-infinity Kalman filter: W must be positive semidefinite")
        self._mask = angle_mask(model)
        self._x = np.zeros(n)
        self._P = np.eye(n)

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        """Start from x0 (n,), P0 (n x n); refuse a theta that fails already at P0.

        The check uses P0 as the first prior with every state measured at meas_std (the
        most the measurements can add), so a refusal here means no sensor set can work.
        """
        x, P = check_belief_init(x0, P0, self.model.n)
        if self.theta > 0.0:
            ok = np.isfinite(self.meas_std) & (self.meas_std > 0)
            i = np.flatnonzero(ok)
            C = selection_matrix(i, self.model.n)
            smallest = hinf_condition(P, C, np.diag(self.meas_std[i] ** 2), self.theta, self.W)
            if not smallest > 0.0:
                raise refuse_theta(self.theta, smallest, "at the initial covariance P0")
        self._x = wrap_states(x, self._mask)
        self._P = P
        return self.belief

    def predict(self, u: FloatArray, dt: float) -> Belief:
        u = np.asarray(u, dtype=np.float64)
        A = transition(self.model, self._x, u, dt)  # A(k) = I + dt Jx at the estimate
        Q = process_noise(self.process_var, self.model.n, dt)
        self._P = hinf_predict(self._P, A, Q)  # eq. 7.116
        x = propagate(self.model, self._x, u, dt, max_step=self.max_step)  # x^-(k+1)
        self._x = wrap_states(x, self._mask)
        return self.belief

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        i, zz = check_idx(idx, z, self.model.n)
        if i.size == 0:
            return self.belief
        R = meas_noise(self.meas_std, i, self.model.state_names)
        C = selection_matrix(i, self.model.n)
        y = residual(zz, self._x[i], self._mask[i])
        x, self._P = hinf_update(self._x, self._P, zz, C, R, self.theta, self.W, innovation=y)
        self._x = wrap_states(x, self._mask)
        return self.belief

    @property
    def belief(self) -> Belief:
        return Belief(self._x.copy(), self._P.copy())
