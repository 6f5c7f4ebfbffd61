"""Kinematic unicycle (eq. 7.1) and car-like vehicle (eq. 7.39).

States x = (x [m], y [m], theta [rad]).
Unicycle inputs u = (v [m/s], omega [rad/s]); car-like inputs u = (v [m/s], phi [rad]),
phi the steering angle, L the wheelbase.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np

from unimoto.models.base import FloatArray, Model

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


def f(x: FloatArray, u: FloatArray, p: UnicycleParams | None = None) -> FloatArray:
    """Eq. 7.1: x_dot = v cos(theta), y_dot = v sin(theta), theta_dot = omega."""
    th = x[2]
    v, w = u[0], u[1]
    return np.array([v * np.cos(th), v * np.sin(th), w])


def jacobians(
    x: FloatArray, u: FloatArray, p: UnicycleParams | None = None
) -> tuple[FloatArray, FloatArray]:
    """Eqs. 7.2 and 7.3, evaluated at (x(t), u(t - Ts))."""
    th = x[2]
    v = u[0]
    c, s = np.cos(th), np.sin(th)
    A = np.array([[0.0, 0.0, -v * s], [0.0, 0.0, v * c], [0.0, 0.0, 0.0]])
    B = np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])
    return A, B


def car_f(x: FloatArray, u: FloatArray, p: CarParams) -> FloatArray:
    """Eq. 7.39: theta_dot = (v / L) tan(phi)."""
    th = x[2]
    v, phi = u[0], u[1]
    return np.array([v * np.cos(th), v * np.sin(th), v * np.tan(phi) / p.wheelbase])


def car_jacobians(x: FloatArray, u: FloatArray, p: CarParams) -> tuple[FloatArray, FloatArray]:
    """Jacobians of eq. 7.39 with respect to (x, y, theta) and (v, phi)."""
    th = x[2]
    v, phi = u[0], u[1]
    c, s = np.cos(th), np.sin(th)
    A = np.array([[0.0, 0.0, -v * s], [0.0, 0.0, v * c], [0.0, 0.0, 0.0]])
    B = np.array(
        [
            [c, 0.0],
            [s, 0.0],
            [np.tan(phi) / p.wheelbase, v / (p.wheelbase * np.cos(phi) ** 2)],
        ]
    )
    return A, B


def unicycle_model(p: UnicycleParams | None = None) -> Model:
    p = p or UnicycleParams()
    return Model(
        name="unicycle",
        state_names=STATE_NAMES,
        input_names=INPUT_NAMES,
        angle_states=ANGLE_STATES,
        f=partial(f, p=p),
        jacobians=partial(jacobians, p=p),
    )


def car_model(p: CarParams | None = None) -> Model:
    p = p or CarParams()
    return Model(
        name="car",
        state_names=STATE_NAMES,
        input_names=CAR_INPUT_NAMES,
        angle_states=ANGLE_STATES,
        f=partial(car_f, p=p),
        jacobians=partial(car_jacobians, p=p),
    )
