"""Compiled twins of the vehicle models' f and Jacobians (models/unicycle.py, motorcycle.py).

A kernel cannot take the `Model` bundle (Python callables), so a model travels as a code
and a parameter vector (`encode`): code UNICYCLE with no parameters, or code MOTORCYCLE with
prm = (p, b, h, g, kappa, lean_steer) of `MotorcycleParams`. `f` and `jacobians` dispatch
on the code. The arithmetic follows the Python functions line by line (their equations and
comments are the reference), products in numpy's forms, tan and x**k through the routines
numpy uses (models/compiled/npmath.py): the results are numpy's bit for bit; tests compare
the two at seeded random points.
"""

from __future__ import annotations

import functools

import numpy as np

from unimoto.models.base import FloatArray, Model
from unimoto.models.compiled.jit import njit
from unimoto.models.compiled.npmath import power, tan

UNICYCLE = 0
MOTORCYCLE = 1


def encode(model: Model) -> tuple[int, FloatArray] | None:
    """(code, prm) of a built-in unicycle or motorcycle model; None for any other model.

    The model's f and jacobians must be the functions of models/unicycle.py or
    models/motorcycle.py with their parameters bound (`unicycle_model`, `motorcycle_model`).
    """
    from unimoto.models import motorcycle, unicycle

    f, jac = model.f, model.jacobians
    if not (isinstance(f, functools.partial) and isinstance(jac, functools.partial)):
        return None
    if f.func is unicycle.f and jac.func is unicycle.jacobians:
        return UNICYCLE, np.zeros(6)
    if f.func is motorcycle.f and jac.func is motorcycle.jacobians:
        p = f.keywords.get("p")
        if not isinstance(p, motorcycle.MotorcycleParams) or jac.keywords.get("p") != p:
            return None
        return MOTORCYCLE, np.array([p.p, p.b, p.h, p.g, p.kappa, 1.0 if p.lean_steer else 0.0])
    return None


# ----------------------------------------------------------------------------- unicycle


@njit
def unicycle_f(x: FloatArray, u: FloatArray) -> FloatArray:
    """Eq. 7.1."""
    th = x[2]
    v, w = u[0], u[1]
    out = np.empty(3)
    out[0] = v * np.cos(th)
    out[1] = v * np.sin(th)
    out[2] = w
    return out


@njit
def unicycle_jacobians(x: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eqs. 7.2 and 7.3."""
    th = x[2]
    v = u[0]
    c, s = np.cos(th), np.sin(th)
    A = np.zeros((3, 3))
    A[0, 2] = -v * s
    A[1, 2] = v * c
    B = np.zeros((3, 2))
    B[0, 0] = c
    B[1, 0] = s
    B[2, 1] = 1.0
    return A, B


# ----------------------------------------------------------------------------- motorcycle


@njit
def motorcycle_gain(x: FloatArray, prm: FloatArray) -> FloatArray:
    """G(x) (7 x 2) of eq. 7.72 (`motorcycle.input_gain`)."""
    P, b, h = prm[0], prm[1], prm[2]
    phi, v, delta = x[3], x[5], x[6]
    c4, c7 = np.cos(phi), np.cos(delta)
    G = np.zeros((7, 2))
    if prm[5] != 0.0:
        G[4, 0] = b * tan(delta) / (P * h)
        G[4, 1] = b * v / (P * h * power(c7, 2.0))
    else:
        G[4, 0] = b * c4 * tan(delta) / (P * h)
        G[4, 1] = b * c4 * v / (P * h * power(c7, 2.0))
    G[5, 0] = 1.0
    G[6, 1] = 1.0
    return G


@njit
def motorcycle_f(x: FloatArray, u: FloatArray, prm: FloatArray) -> FloatArray:
    """x_dot = f(x) + G(x) u (eqs. 7.71-7.72 corrected; `motorcycle.drift`, `motorcycle.f`)."""
    P, b, h, g, kappa = prm[0], prm[1], prm[2], prm[3], prm[4]
    lean_steer = prm[5] != 0.0
    psi, phi, phi_dot, v, delta = x[2], x[3], x[4], x[5], x[6]
    sigma = tan(delta) / P
    if lean_steer:
        sigma = sigma / np.cos(phi)
    s4, c4 = np.sin(phi), np.cos(phi)
    num = g * s4 + c4 * (1.0 + kappa + h * sigma * s4) * sigma * power(v, 2.0)
    if lean_steer:
        num = num + b * c4 * v * sigma * tan(phi) * phi_dot
    roll = num / h
    d = np.empty(7)
    d[0] = v * np.cos(psi)
    d[1] = v * np.sin(psi)
    d[2] = v * sigma
    d[3] = phi_dot
    d[4] = roll
    d[5] = 0.0
    d[6] = 0.0
    return d + motorcycle_gain(x, prm) @ u


@njit
def motorcycle_jacobians(
    x: FloatArray, u: FloatArray, prm: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """A (7 x 7), B = G(x) (7 x 2): eqs. 7.74-7.78 (`motorcycle.jacobians`)."""
    P, b, h, g, k = prm[0], prm[1], prm[2], prm[3], prm[4]
    psi, phi, phi_dot, v, delta = x[2], x[3], x[4], x[5], x[6]
    u1, u2 = u[0], u[1]
    s3, c3 = np.sin(psi), np.cos(psi)
    s7, c7 = np.sin(delta), np.cos(delta)
    A = np.zeros((7, 7))
    A[0, 2] = -v * s3
    A[0, 5] = c3
    A[1, 2] = v * c3
    A[1, 5] = s3
    A[3, 4] = 1.0
    if prm[5] != 0.0:  # lean_steer: `motorcycle._lean_steer_jacobians`
        c4, t4 = np.cos(phi), tan(phi)
        q = tan(delta) / P
        dq = 1.0 / (P * power(c7, 2.0))
        sigma = q / c4
        A[2, 3] = v * sigma * t4
        A[2, 5] = sigma
        A[2, 6] = v * dq / c4
        A[4, 3] = (
            g * c4 + (h * power(q, 2.0) * power(v, 2.0) + b * q * phi_dot * v) / power(c4, 2.0)
        ) / h
        A[4, 4] = b * q * t4 * v / h
        A[4, 5] = (
            2.0 * (1.0 + k) * q * v + 2.0 * h * power(q, 2.0) * t4 * v + b * q * t4 * phi_dot
        ) / h
        A[4, 5] += b * u2 * dq / h
        A[4, 6] = (
            dq
            * (
                (1.0 + k) * power(v, 2.0)
                + 2.0 * h * q * t4 * power(v, 2.0)
                + b * t4 * phi_dot * v
                + b * u1
            )
            / h
        )
        A[4, 6] += b * v * u2 * 2.0 * s7 / (P * power(c7, 3.0) * h)
    else:
        s4, c4 = np.sin(phi), np.cos(phi)
        sigma = tan(delta) / P
        dsigma = 1.0 / (P * power(c7, 2.0))
        K = (1.0 + k + h * sigma * s4) * sigma * power(v, 2.0)
        M = b * (u1 * sigma + u2 * v / (P * power(c7, 2.0)))
        A[2, 5] = sigma
        A[2, 6] = v * dsigma
        A[4, 3] = (g * c4 - s4 * (K + M) + c4 * h * power(sigma, 2.0) * power(v, 2.0) * c4) / h
        A[4, 5] = (
            c4 * (2.0 * sigma * v * (1.0 + k + h * sigma * s4) + b * u2 / (P * power(c7, 2.0))) / h
        )
        dK7 = dsigma * power(v, 2.0) * (1.0 + k + 2.0 * h * sigma * s4)
        dM7 = b * (u1 * dsigma + 2.0 * u2 * v * s7 / (P * power(c7, 3.0)))
        A[4, 6] = c4 * (dK7 + dM7) / h
    return A, motorcycle_gain(x, prm)


# ----------------------------------------------------------------------------- dispatch


@njit
def f(code: int, prm: FloatArray, x: FloatArray, u: FloatArray) -> FloatArray:
    """x_dot (n,) of the model `code` at (x (n,), u (m,))."""
    if code == UNICYCLE:
        return unicycle_f(x, u)
    return motorcycle_f(x, u, prm)


@njit
def jacobians(
    code: int, prm: FloatArray, x: FloatArray, u: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(A (n x n), B (n x m)) of the model `code` at (x, u)."""
    if code == UNICYCLE:
        return unicycle_jacobians(x, u)
    return motorcycle_jacobians(x, u, prm)


@njit
def wrap(a: float) -> float:
    """An angle wrapped to [-pi, pi) (`models.base.wrap_angle`)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit
def angle_flags(code: int) -> np.ndarray:
    """(n,) True for the angle states of the model `code` (unicycle: theta; motorcycle:
    psi, phi, delta)."""
    if code == UNICYCLE:
        out = np.zeros(3, dtype=np.bool_)
        out[2] = True
        return out
    out = np.zeros(7, dtype=np.bool_)
    out[2] = True
    out[3] = True
    out[6] = True
    return out
