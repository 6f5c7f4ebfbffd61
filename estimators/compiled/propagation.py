"""Compiled twins of the shared filter helpers of estimators/ekf.py: the RK4 mean
propagation, the first-order transition I + dt Jx (eq. 7.63) and angle wrapping."""

from __future__ import annotations

import math

import numpy as np

from unimoto.models.base import FloatArray
from unimoto.models import vehicles
from unimoto.models.compiled.jit import njit


@njit
def wrap_states(x: FloatArray, mask: np.ndarray) -> FloatArray:
    """x (n,) with the entries flagged in mask wrapped to [-pi, pi) (`ekf.wrap_states`)."""
    out = x.copy()
    for i in range(len(x)):
        if mask[i]:
            out[i] = vehicles.wrap(out[i])
    return out


@njit
def propagate(
    code: int, prm: FloatArray, x: FloatArray, u: FloatArray, dt: float, max_step: float
) -> FloatArray:
    """x(t + dt) of x_dot = f(x, u), u held, RK4 in ceil(dt / max_step) steps (`ekf.propagate`)."""
    steps = max(1, int(math.ceil(dt / max_step - 1e-9)))
    h = dt / steps
    for _ in range(steps):
        k1 = vehicles.f(code, prm, x, u)
        k2 = vehicles.f(code, prm, x + 0.5 * h * k1, u)
        k3 = vehicles.f(code, prm, x + 0.5 * h * k2, u)
        k4 = vehicles.f(code, prm, x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


@njit
def transition(code: int, prm: FloatArray, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """A (n x n) = I + dt Jx(x, u) (eq. 7.63, `ekf.transition`)."""
    jx, _ = vehicles.jacobians(code, prm, x, u)
    return np.eye(len(x)) + dt * jx


@njit
def selection(idx: np.ndarray, n: int) -> FloatArray:
    """C (k x n): the rows of I named by idx (eq. 7.64)."""
    C = np.zeros((len(idx), n))
    for r in range(len(idx)):
        C[r, idx[r]] = 1.0
    return C
