"""Identification: the paper model's parameters read off a compiled motorcycle model.

Every function here is a pure function of the compiled MjModel (it works on an MjData of
its own): the plant, the tests and the benchmark call them on any variant of the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from unimoto.harness.plants.motorcycle.frame import ground_contact
from unimoto.harness.plants.motorcycle.pose import stand_upright
from unimoto.harness.plants.motorcycle.spec import Parts
from unimoto.models.motorcycle import MotorcycleParams

SETTLE_STEPS = 300  # physics steps standing still to measure the tyres' static sink


@dataclass(frozen=True)
class Identity:
    """What the controller's model may know of the vehicle, measured on its nominal build.

    params: p, b, h, g of the paper model (kappa = 0, the chapter's model).
    gyro_kappa: the wheels' gyroscopic ratio kappa = I_s / (m h r_w) (`MotorcycleParams.kappa`,
      an opt-in model term): each wheel's inertia about its spin axis over its tyre radius,
      summed, / (m h), m the total mass. Mass-scale invariant.
    crown_kappa: the tyres' crown ratio a / (h - a) (`MotorcycleParams.kappa` too, opt-in):
      a = w^2 / r is the lateral radius of curvature of the ellipsoid tyre (half-width w,
      radius r) where it touches the ground. A leaned tyre rolls on its crown, so its contact
      moves a sin(phi) towards the lean and the bike must lean more: the static balance about
      the contact, g (h - a) sin(phi) = sigma v^2 (a + (h - a) cos(phi)), is the point-mass
      balance with a factor 1 + a / ((h - a) cos(phi)) on the centripetal term, taken at
      cos(phi) = 1 here.
    """

    params: MotorcycleParams
    gyro_kappa: float
    crown_kappa: float


def measure_params(m: mujoco.MjModel, parts: Parts) -> MotorcycleParams:
    """p, b, h, g of the model standing upright and straight (no sink): wheelbase, CoM
    distance ahead of the rear contact, CoM height, gravity."""
    d = mujoco.MjData(m)
    stand_upright(m, d, parts, sink=0.0)
    rear = ground_contact(d.xpos[parts.rear], d.xmat[parts.rear].reshape(3, 3)[:, 1])
    front = ground_contact(d.xpos[parts.front], d.xmat[parts.front].reshape(3, 3)[:, 1])
    com = d.subtree_com[parts.frame]
    fwd = d.xmat[parts.frame].reshape(3, 3)[:, 0]
    return MotorcycleParams(
        p=float(np.linalg.norm((front - rear)[:2])),
        b=float(np.dot(com - rear, fwd)),
        h=float(com[2]),
        g=float(-m.opt.gravity[2]),
    )


def gyro_kappa(m: mujoco.MjModel, parts: Parts, h: float) -> float:
    """sum_w I_w / r_w / (m h) [-]: I_w the wheel's inertia about its hinge (spin) axis."""
    ratio = 0.0
    for body, tyre in ((parts.rear, parts.rear_tyre), (parts.front, parts.front_tyre)):
        jnt = int(m.body_jntadr[body])
        R9 = np.zeros(9)
        mujoco.mju_quat2Mat(R9, m.body_iquat[body])
        R = R9.reshape(3, 3)  # inertial frame -> body frame
        axis = R.T @ m.jnt_axis[jnt]  # spin axis in the principal-axes frame
        spin = float(axis @ (m.body_inertia[body] * axis)) / float(axis @ axis)
        ratio += spin / float(m.geom_size[tyre, 0])
    mass = float(np.sum(m.body_mass))
    return ratio / (mass * h)


def crown_kappa(m: mujoco.MjModel, parts: Parts, h: float) -> float:
    """a / (h - a) [-], a = w^2 / r the tyres' mean crown radius at the contact [m]."""
    size = m.geom_size
    a = float(np.mean([size[g, 1] ** 2 / size[g, 0] for g in (parts.rear_tyre, parts.front_tyre)]))
    return a / (h - a)


def identify(m: mujoco.MjModel, parts: Parts) -> Identity:
    """The Identity of the vehicle compiled in `m` (call it on the nominal build)."""
    params = measure_params(m, parts)
    return Identity(params, gyro_kappa(m, parts, params.h), crown_kappa(m, parts, params.h))


def static_sink(m: mujoco.MjModel, parts: Parts) -> float:
    """Vertical offset [m] of the frame after it stands still on its tyres for SETTLE_STEPS."""
    d = mujoco.MjData(m)
    stand_upright(m, d, parts, sink=0.0)
    z0 = float(d.qpos[parts.qpos_root + 2])
    for _ in range(SETTLE_STEPS):
        mujoco.mj_step(m, d)
    return float(d.qpos[parts.qpos_root + 2]) - z0
