"""Frame kinematics of the motorcycle: Euler angles, a thin wheel's ground contact, the
rolling radius of a leaned ellipsoid tyre. Pure functions of numbers and arrays; the ones
the plant's step uses are kernels (models/kernel.py)."""

from __future__ import annotations

import math

import numpy as np

from unimoto.models.base import FloatArray
from unimoto.models.kernel import kernel
from unimoto.models.primitives import arctan2


def euler_zyx_matrix(psi: float, theta: float, phi: float) -> FloatArray:
    """R = Rz(psi) Ry(theta) Rx(phi) (3 x 3): heading, pitch, roll about the forward axis."""
    cz, sz = np.cos(psi), np.sin(psi)
    cy, sy = np.cos(theta), np.sin(theta)
    cx, sx = np.cos(phi), np.sin(phi)
    Rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    return np.asarray(Rz @ Ry @ Rx)


def yaw_pitch_roll(R: FloatArray) -> tuple[float, float, float]:
    """Z-Y-X Euler angles (psi, theta, phi) [rad] of R = Rz(psi) Ry(theta) Rx(phi)."""
    psi = float(np.arctan2(R[1, 0], R[0, 0]))  # heading of the forward axis on the ground
    theta = float(np.arcsin(min(max(-R[2, 0], -1.0), 1.0)))  # np.clip's value, without its cost
    return psi, theta, roll(R)


def roll(R: FloatArray) -> float:
    """The roll phi [rad] of R = Rz(psi) Ry(theta) Rx(phi)."""
    return float(arctan2(float(R[2, 1]), float(R[2, 2])))


@kernel
def ground_contact(centre: FloatArray, axle: FloatArray) -> FloatArray:
    """Contact point (3,) on the ground z = 0 of a thin wheel with centre (3,) and axle (3,).

    The point lies in the wheel's plane, straight "down" from the centre within that plane
    (the direction of -z with its component along the axle removed), where that line meets
    the ground. At a lean phi it sits about r sin(phi) sideways of the centre's projection.
    """
    a = axle / math.sqrt(np.dot(axle, axle))
    down = np.empty(3)  # -e_z minus its component along a
    down[0] = 0.0 + a[2] * a[0]
    down[1] = 0.0 + a[2] * a[1]
    down[2] = -1.0 + a[2] * a[2]
    down = down / math.sqrt(np.dot(down, down))
    return centre + (centre[2] / -down[2]) * down


@kernel
def rolling_radius(r: float, half_width: float, phi: float) -> float:
    """Distance [m] from the axle to the lowest point of an ellipsoid tyre at lean phi.

    The lowest point of the ellipsoid (half-sizes r, w, r) leaned by phi is at distance
    r^2 cos(phi) / sqrt(r^2 cos^2(phi) + w^2 sin^2(phi)) from the axle line: the wheel rolls on
    a radius a little under r (0.05 % at 0.3 rad for w / r = 0.1).
    """
    c, s = np.cos(phi), np.sin(phi)
    return r * r * c / np.hypot(r * c, half_width * s)
