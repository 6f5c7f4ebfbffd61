"""The built-in models by code, for kernels that serve any of them.

A kernel cannot take the `Model` bundle (Python callables), so a model travels as its code
and parameter vector (`Model.code`, `Model.prm`): UNICYCLE (eq. 7.1, no parameters), CAR
(eq. 7.39, prm[0] the wheelbase) or MOTORCYCLE (prm = `MotorcycleParams.vector()`).
"""

from __future__ import annotations

import numpy as np

from unimoto.models import motorcycle, unicycle
from unimoto.models.base import CAR, MOTORCYCLE, N_PRM, UNICYCLE, FloatArray, Model
from unimoto.models.kernel import kernel

__all__ = [
    "CAR",
    "MOTORCYCLE",
    "N_PRM",
    "UNICYCLE",
    "angle_flags",
    "encode",
    "f",
    "jacobians",
    "wrap",
]


@kernel
def f(code: int, prm: FloatArray, x: FloatArray, u: FloatArray) -> FloatArray:
    """x_dot (n,) of the model `code` at (x (n,), u (m,))."""
    if code == UNICYCLE:
        return unicycle.f(x, u)
    if code == CAR:
        return unicycle.car_f(x, u, prm)
    return motorcycle.f(x, u, prm)


@kernel
def jacobians(
    code: int, prm: FloatArray, x: FloatArray, u: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(A (n x n), B (n x m)) of the model `code` at (x, u)."""
    if code == UNICYCLE:
        return unicycle.jacobians(x, u)
    if code == CAR:
        return unicycle.car_jacobians(x, u, prm)
    return motorcycle.jacobians(x, u, prm)


@kernel
def wrap(a: float) -> float:
    """An angle wrapped to [-pi, pi) (`models.base.wrap_angle` of one angle)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@kernel
def angle_flags(code: int) -> np.ndarray:
    """(n,) True for the angle states of the model `code` (unicycle and car: theta;
    motorcycle: psi, phi, delta)."""
    if code != MOTORCYCLE:
        out = np.zeros(3, dtype=np.bool_)
        out[2] = True
        return out
    out = np.zeros(7, dtype=np.bool_)
    out[2] = True
    out[3] = True
    out[6] = True
    return out


def encode(model: Model) -> tuple[int, FloatArray] | None:
    """(code, prm) of a built-in model, None for a model without kernels (code < 0)."""
    return (model.code, model.prm) if model.code >= 0 else None


@kernel
def rk4_step(code: int, prm: FloatArray, x: FloatArray, u: FloatArray, h: float) -> FloatArray:
    """One classical Runge-Kutta step of x_dot = f(x, u) of the model `code` over h [s],
    u held."""
    k1 = f(code, prm, x, u)
    k2 = f(code, prm, x + 0.5 * h * k1, u)
    k3 = f(code, prm, x + 0.5 * h * k2, u)
    k4 = f(code, prm, x + h * k3, u)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
