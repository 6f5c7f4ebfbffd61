"""Compiled twin of the extended Kalman filter (estimators/ekf.py, eqs. 7.59-7.64).

The arithmetic is filterpy's ExtendedKalmanFilter as estimators/ekf.py drives it: time
update P^- = A P A' + Q with A = I + dt Jx, the mean by RK4; measurement update with
C = I[idx], the wrapped innovation, K = P C' (C P C' + R)^-1 and the Joseph form for P.
`CompiledEKF` is the same object as `EKF` with these two steps compiled.
"""

from __future__ import annotations

import numpy as np

from unimoto.estimators.compiled.inputs import kernel_inputs
from unimoto.estimators.compiled.propagation import propagate, selection, transition, wrap_states
from unimoto.estimators.ekf import EKF
from unimoto.models.base import FloatArray
from unimoto.models.belief import Belief
from unimoto.models import vehicles
from unimoto.models.compiled.jit import njit
from unimoto.models.linalg import inv_as_scipy


@njit
def predict(
    code: int,
    prm: FloatArray,
    mask: np.ndarray,
    x: FloatArray,
    P: FloatArray,
    u: FloatArray,
    dt: float,
    Q: FloatArray,
    max_step: float,
) -> tuple[FloatArray, FloatArray]:
    """(x^-, P^-): eq. 7.61 with A = I + dt Jx at (x, u) (eq. 7.63)."""
    A = transition(code, prm, x, u, dt)
    x_minus = wrap_states(propagate(code, prm, x, u, dt, max_step), mask)
    P_minus = (A @ P) @ A.T + Q  # P^- = A P A' + Q (filterpy's dot(F, P).dot(F.T) + Q)
    return x_minus, P_minus


@njit
def update(
    mask: np.ndarray, x: FloatArray, P: FloatArray, z: FloatArray, idx: np.ndarray, R: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(x, P) after fusing z (k,) of the states idx (k,) with noise R (k x k) (eq. 7.64)."""
    n = len(x)
    C = selection(idx, n)
    PHT = P @ C.T
    S = C @ PHT + R
    K = PHT @ inv_as_scipy(S)  # filterpy: scipy.linalg.inv
    y = np.empty(len(idx))
    for r in range(len(idx)):
        d = z[r] - x[idx[r]]
        y[r] = vehicles.wrap(d) if mask[idx[r]] else d
    x_new = x + K @ y
    I_KH = np.eye(n) - K @ C
    P_new = (I_KH @ P) @ I_KH.T + (K @ R) @ K.T
    return wrap_states(x_new, mask), P_new


class CompiledEKF(EKF):
    """`EKF` with predict and update compiled; model: a built-in one (`vehicles.encode`)."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self._prepare()

    def _prepare(self) -> None:
        """The model's kernel code and parameters (after the Python filter's set-up)."""
        self._code, self._prm, self._inputs = kernel_inputs(
            self.model, self.process_var, self.meas_std
        )

    def predict(self, u: FloatArray, dt: float) -> Belief:
        kf = self._kf
        Q = self._inputs.Q(float(dt))
        kf.x, kf.P = predict(
            self._code,
            self._prm,
            self._mask,
            np.ascontiguousarray(kf.x, dtype=np.float64),
            np.ascontiguousarray(kf.P, dtype=np.float64),
            np.ascontiguousarray(u, dtype=np.float64),
            float(dt),
            Q,
            self.max_step,
        )
        return self.belief

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        i, zz, R = self._inputs.measured(z, idx)
        if i.size == 0:
            return self.belief
        kf = self._kf
        kf.x, kf.P = update(
            self._mask,
            np.ascontiguousarray(kf.x, dtype=np.float64),
            np.ascontiguousarray(kf.P, dtype=np.float64),
            np.ascontiguousarray(zz),
            i,
            R,
        )
        return self.belief
