"""Compiled twins of the MuJoCo motorcycle plant's per-step Python (plants/motorcycle/plant.py).

`state` is `MotorcyclePlant.state` and `planar_velocity` (frame kinematics, the rear
contact, Z-Y-X Euler angles and rates) on MjData's arrays; `advance` is the physics-step
loop of `MotorcyclePlant.advance` (rolling radius, set-point integration, mj_step by
address, mj_kinematics at the end). The arithmetic follows the Python line by line, with
numpy's arctan2, arcsin and tan (models/compiled/npmath.py), so the numbers are the
Python plant's bit for bit (tests/test_plant_kernels.py).
"""

from __future__ import annotations

import math

import numpy as np

from unimoto.harness.plants.compiled.mjcalls import mj_kinematics, mj_step
from unimoto.models.base import FloatArray
from unimoto.models.compiled.jit import njit
from unimoto.models.primitives import arcsin, arctan2, tan


@njit
def ground_contact(centre: FloatArray, axle: FloatArray) -> FloatArray:
    """`frame.ground_contact`: where the thin wheel (centre (3,), axle (3,)) meets z = 0."""
    a = axle / math.sqrt(np.dot(axle, axle))
    down = np.empty(3)
    down[0] = 0.0 + a[2] * a[0]
    down[1] = 0.0 + a[2] * a[1]
    down[2] = -1.0 + a[2] * a[2]
    down = down / math.sqrt(np.dot(down, down))
    return centre + (centre[2] / -down[2]) * down


@njit
def state(
    xpos: FloatArray,
    xmat: FloatArray,
    qvel: FloatArray,
    qpos: FloatArray,
    frame: int,
    rear: int,
    dr: int,
    steer: int,
    x: FloatArray,
    vel: FloatArray,
) -> tuple[float, bool]:
    """Fill x (7,) with the paper state and vel (2,) with the planar velocity of the rear
    frame's point at the rear contact; returns the roll phi [rad] (for the roll limit) and
    whether qpos and qvel are finite (`health.instability`'s first test)."""
    finite = True
    for a in (qpos, qvel):
        for i in range(len(a)):
            if not np.isfinite(a[i]):
                finite = False
    R = np.ascontiguousarray(xmat[frame]).reshape((3, 3))
    centre = xpos[frame]
    axle = np.empty(3)
    axle[0], axle[1], axle[2] = xmat[rear, 1], xmat[rear, 4], xmat[rear, 7]
    contact = ground_contact(xpos[rear], axle)
    w = R @ np.ascontiguousarray(qvel[dr + 3 : dr + 6])  # world angular velocity
    r = contact - centre
    wx, wy, wz = w[0], w[1], w[2]
    spin = np.empty(3)
    spin[0] = wy * r[2] - wz * r[1]
    spin[1] = wz * r[0] - wx * r[2]
    spin[2] = wx * r[1] - wy * r[0]
    v3 = qvel[dr : dr + 3] + spin
    psi = arctan2(R[1, 0], R[0, 0])
    theta = arcsin(min(max(-R[2, 0], -1.0), 1.0))
    phi = arctan2(R[2, 1], R[2, 2])
    bx, by, bz = qvel[dr + 3], qvel[dr + 4], qvel[dr + 5]  # body-frame angular velocity
    phi_dot = bx + (by * np.sin(phi) + bz * np.cos(phi)) * tan(theta)
    x[0], x[1], x[2], x[3] = contact[0], contact[1], psi, phi
    x[4] = phi_dot
    x[5] = v3[0] * np.cos(psi) + v3[1] * np.sin(psi)
    x[6] = qpos[steer]
    vel[0], vel[1] = v3[0], v3[1]
    return phi, finite


@njit
def advance(
    m_addr: int,
    d_addr: int,
    ctrl: FloatArray,
    xmat: FloatArray,
    frame: int,
    radius: float,
    half_width: float,
    sink: float,
    v_sp: float,
    delta_sp: float,
    v_dot: float,
    delta_dot: float,
    dt: float,
    steps: int,
    act: np.ndarray,
    force: FloatArray,
    bounds: FloatArray,
    saturated: np.ndarray,
) -> tuple[float, float, float]:
    """`steps` physics steps with the set-points integrated (act: drive, steer, rate
    actuators); returns (v_sp, delta_sp, rolling radius) for the plant to keep, and fills
    saturated (3,) with `ActuatorLimits.saturated` of the act actuators at the end
    (force: MjData's actuator_force; bounds (4 x 3): force_lo, force_hi, ctrl_lo, ctrl_hi)."""
    R = xmat[frame]  # row-major 3 x 3: R[2, 1], R[2, 2] at 7, 8
    phi = arctan2(R[7], R[8])
    c, s = np.cos(phi), np.sin(phi)
    r_roll = radius * radius * c / np.hypot(radius * c, half_width * s) + 0.5 * sink
    for _ in range(steps):
        v_sp += v_dot * dt
        delta_sp += delta_dot * dt
        ctrl[act[0]] = v_sp / r_roll  # rear wheel rate [rad/s]
        ctrl[act[1]] = delta_sp  # steering angle [rad]
        ctrl[act[2]] = delta_dot  # steering rate [rad/s]
        mj_step(m_addr, d_addr)
    mj_kinematics(m_addr, d_addr)  # mj_step leaves xpos / xmat at its last step's start
    for i in range(3):
        f, c = force[act[i]], ctrl[act[i]]
        saturated[i] = (
            f <= bounds[0, i] or f >= bounds[1, i] or c <= bounds[2, i] or c >= bounds[3, i]
        )
    return v_sp, delta_sp, r_roll
