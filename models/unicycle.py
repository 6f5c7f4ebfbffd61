"""Kinematic unicycle (eq. 7.1) and car-like vehicle (eq. 7.39).

States x = (x [m], y [m], theta [rad]).
Unicycle inputs u = (v [m/s], omega [rad/s]); car-like inputs u = (v [m/s], phi [rad]),
phi the steering angle, L the wheelbase (prm[0]).

f and the Jacobians are kernels (models/kernel.py): one source, run as written from
Python or compiled into an entry.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from unimoto.models.base import CAR, N_PRM, UNICYCLE, FloatArray, Model
from unimoto.models.kernel import kernel
from unimoto.models.primitives import power, tan

STATE_NAMES = ("x", "y", "theta")
INPUT_NAMES = ("v", "omega")
CAR_INPUT_NAMES = ("v", "phi")
ANGLE_STATES = (2,)


@dataclass(frozen=True)
class UnicycleParams:
    """The kinematic unicycle has no physical parameters."""


@dataclass(frozen=True)
class CarParams:
    wheelbase: float = 0.5  # L [m], distance between rear and front axle


@kernel
def f(x: FloatArray, u: FloatArray) -> FloatArray:
    """Eq. 7.1: x_dot = v cos(theta), y_dot = v sin(theta), theta_dot = omega."""
    th = x[2]
    v, w = u[0], u[1]
    out = np.empty(3)
    out[0] = v * np.cos(th)
    out[1] = v * np.sin(th)
    out[2] = w
    return out


@kernel
def jacobians(x: FloatArray, u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Eqs. 7.2 and 7.3, evaluated at (x(t), u(t - Ts))."""
    th = x[2]
    v = u[0]
    c, s = np.cos(th), np.sin(th)
    A = np.zeros((3, 3))
    A[0, 2] = -v * s  # d x_dot / d theta
    A[1, 2] = v * c  # d y_dot / d theta
    B = np.zeros((3, 2))
    B[0, 0] = c
    B[1, 0] = s
    B[2, 1] = 1.0
    return A, B


@kernel
def car_f(x: FloatArray, u: FloatArray, prm: FloatArray) -> FloatArray:
    """Eq. 7.39: theta_dot = (v / L) tan(phi), L = prm[0]."""
    th = x[2]
    v, phi = u[0], u[1]
    out = np.empty(3)
    out[0] = v * np.cos(th)
    out[1] = v * np.sin(th)
    out[2] = v * tan(phi) / prm[0]
    return out


@kernel
def car_jacobians(x: FloatArray, u: FloatArray, prm: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Jacobians of eq. 7.39 with respect to (x, y, theta) and (v, phi)."""
    th = x[2]
    v, phi = u[0], u[1]
    L = prm[0]
    c, s = np.cos(th), np.sin(th)
    A = np.zeros((3, 3))
    A[0, 2] = -v * s
    A[1, 2] = v * c
    B = np.zeros((3, 2))
    B[0, 0] = c
    B[1, 0] = s
    B[2, 0] = tan(phi) / L
    B[2, 1] = v / (L * power(np.cos(phi), 2.0))
    return A, B


def unicycle_model(p: UnicycleParams | None = None) -> Model:
    """The unicycle of eq. 7.1 as the `Model` bundle controllers and estimators use."""
    return Model(
        name="unicycle",
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        angle_states=ANGLE_STATES,
        f=f,
        jacobians=jacobians,
        code=UNICYCLE,
        prm=np.zeros(N_PRM),
    )


def car_model(p: CarParams | None = None) -> Model:
    """The car-like vehicle of eq. 7.39 as a `Model` bundle."""
    p = p or CarParams()
    prm = np.zeros(N_PRM)
    prm[0] = p.wheelbase
    return Model(
        name="car",
        state_names=STATE_NAMES,
        input_names=CAR_INPUT_NAMES,
        angle_states=ANGLE_STATES,
        f=partial(car_f, prm=prm),
        jacobians=partial(car_jacobians, prm=prm),
        code=CAR,
        prm=prm,
    )
