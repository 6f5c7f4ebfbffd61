"""Compiled twin of the H-infinity Kalman filter (estimators/hinf_kf.py, eqs. 7.115-7.116).

`CompiledHInfinityKF` is `HInfinityKF` with its time and measurement updates compiled. A
refusal (theta no longer admissible, D singular) is left to the Python update, which
raises the filter's own EstimatorError with its message.
"""

from __future__ import annotations

import numpy as np

from unimoto.estimators.compiled.inputs import kernel_inputs
from unimoto.estimators.compiled.propagation import propagate, selection, transition, wrap_states
from unimoto.estimators.hinf_kf import HInfinityKF
from unimoto.models.base import FloatArray
from unimoto.models.belief import Belief
from unimoto.models import vehicles
from unimoto.models.compiled.jit import njit
from unimoto.models.linalg import gesv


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
    """Eq. 7.116: P^-(k+1) = A P A' + Q (symmetrized), x^-(k+1) by RK4 (`hinf_kf.predict`)."""
    A = transition(code, prm, x, u, dt)
    Pn = (A @ P) @ A.T + Q
    Pn = 0.5 * (Pn + Pn.T)
    return wrap_states(propagate(code, prm, x, u, dt, max_step), mask), Pn


@njit
def update(
    mask: np.ndarray,
    x: FloatArray,
    P: FloatArray,
    z: FloatArray,
    idx: np.ndarray,
    R: FloatArray,
    theta: float,
    W: FloatArray,
) -> tuple[bool, FloatArray, FloatArray]:
    """(ok, x, P) of eq. 7.115 with C = I[idx]; ok False (or LinAlgError: D singular) where
    `hinf_kf.hinf_update` raises."""
    n = len(x)
    C = selection(idx, n)
    if theta != 0.0:
        info = np.linalg.inv(P) - theta * W
        if C.shape[0]:
            info = info + C.T @ np.linalg.solve(R, C)
        smallest = np.linalg.eigvalsh(0.5 * (info + info.T))[0]
        if not smallest > 0.0:
            return False, x, P
    info_r, Rinv_C = gesv(R, C)  # R^-1 C, LAPACK dgesv as numpy's solve
    M = np.eye(n) - (theta * W) @ P + (C.T @ Rinv_C) @ P
    info_m, D = gesv(M, np.eye(n))  # numpy's inv: dgesv with the identity
    if info_r != 0 or info_m != 0:  # singular: the Python filter raises
        return False, x, P
    K = (P @ D) @ Rinv_C.T
    y = np.empty(len(idx))
    for r in range(len(idx)):
        d = z[r] - x[idx[r]]
        y[r] = vehicles.wrap(d) if mask[idx[r]] else d
    x_new = x + K @ y
    PD = P @ D
    return True, wrap_states(x_new, mask), 0.5 * (PD + PD.T)


class CompiledHInfinityKF(HInfinityKF):
    """`HInfinityKF` with predict and update compiled; model: a built-in one."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self._prepare()

    def _prepare(self) -> None:
        """The model's kernel code and parameters (after the Python filter's set-up)."""
        self._code, self._prm, self._inputs = kernel_inputs(
            self.model, self.process_var, self.meas_std
        )

    def predict(self, u: FloatArray, dt: float) -> Belief:
        Q = self._inputs.Q(float(dt))
        self._x, self._P = predict(
            self._code,
            self._prm,
            self._mask,
            self._x,
            self._P,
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
        try:
            ok, x, P = update(
                self._mask, self._x, self._P, np.ascontiguousarray(zz), i, R,
                self.theta, self.W,
            )  # fmt: skip
        except np.linalg.LinAlgError:
            ok = False
        if not ok:
            return super().update(z, idx)  # raises the filter's EstimatorError
        self._x, self._P = x, P
        return self.belief
