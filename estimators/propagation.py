"""What every filter of this package shares, as kernels (models/kernel.py): the mean
propagation through the model, the first-order transition, angle wrapping, the selection
matrix and the noise matrices.

The mean is propagated through the nonlinear model by RK4 with the input held over dt
(eq. 7.61), the covariance through A = I + dt Jx (eq. 7.63, for any built-in model); a
measurement selects states by index, C = rows of I (eq. 7.64). Angle states (theta, psi,
phi, delta) are wrapped to [-pi, pi), their innovations too. A model travels as its kernel
code and parameters (models/vehicles.py).
"""

from __future__ import annotations

import math

import numpy as np

from unimoto.models import vehicles
from unimoto.models.base import FloatArray
from unimoto.models.kernel import kernel

__all__ = [
    "meas_noise",
    "measured_std_ok",
    "process_noise",
    "propagate",
    "residual",
    "selection",
    "transition",
    "wrap_states",
]


@kernel
def wrap_states(x: FloatArray, mask: np.ndarray) -> FloatArray:
    """x (n,) with the entries flagged in mask (n,) wrapped to [-pi, pi) (a copy)."""
    out = x.copy()
    for i in range(len(x)):
        if mask[i]:
            out[i] = vehicles.wrap(out[i])
    return out


@kernel
def residual(a: FloatArray, b: FloatArray, mask: np.ndarray) -> FloatArray:
    """a - b (k,), the entries flagged in mask (k,) wrapped to [-pi, pi)."""
    d = np.empty(len(a))
    for i in range(len(a)):
        d[i] = a[i] - b[i]
        if mask[i]:
            d[i] = vehicles.wrap(d[i])
    return d


@kernel
def propagate(
    code: int, prm: FloatArray, x: FloatArray, u: FloatArray, dt: float, max_step: float
) -> FloatArray:
    """x(t + dt) (n,) of x_dot = f(x, u) of the model `code`, u (m,) held, by RK4 in
    ceil(dt / max_step) equal steps (eq. 7.61, the mean)."""
    steps = max(1, int(math.ceil(dt / max_step - 1e-9)))
    h = dt / steps
    for _ in range(steps):
        k1 = vehicles.f(code, prm, x, u)
        k2 = vehicles.f(code, prm, x + 0.5 * h * k1, u)
        k3 = vehicles.f(code, prm, x + 0.5 * h * k2, u)
        k4 = vehicles.f(code, prm, x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


@kernel
def transition(code: int, prm: FloatArray, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """A (n x n) = I + dt Jx(x, u): the first-order discrete transition (eq. 7.63)."""
    jx, _ = vehicles.jacobians(code, prm, x, u)
    return np.eye(len(x)) + dt * jx


@kernel
def selection(idx: np.ndarray, n: int) -> FloatArray:
    """C (k x n): the rows of I named by idx (k,) (eq. 7.64)."""
    C = np.zeros((len(idx), n))
    for r in range(len(idx)):
        C[r, idx[r]] = 1.0
    return C


@kernel
def process_noise(process_var: FloatArray, dt: float) -> FloatArray:
    """Q (n x n) over one step of dt [s]: diag(process_var) dt.

    process_var (n,) is the intensity of white process noise per state, per second
    ([state unit]^2 / s), so a filter behaves the same at any loop rate. The seed's
    sigma^2 = 1e-3 per step at 100 Hz is process_var = 0.1.
    """
    return np.diag(process_var * dt)


@kernel
def meas_noise(meas_std: FloatArray, idx: np.ndarray) -> FloatArray:
    """R (k x k) = diag(meas_std[idx]^2) of the measured states idx (k,)."""
    k = len(idx)
    R = np.zeros((k, k))
    for r in range(k):
        s = meas_std[idx[r]]
        R[r, r] = s * s
    return R


@kernel
def measured_std_ok(meas_std: FloatArray, idx: np.ndarray) -> bool:
    """Whether meas_std (n,) is finite and > 0 at every measured state idx (k,)."""
    for r in range(len(idx)):
        s = meas_std[idx[r]]
        if not (np.isfinite(s) and s > 0.0):
            return False
    return True
