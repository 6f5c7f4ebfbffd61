"""The MuJoCo motorcycle plant's control-period work, written once as kernels over its record.

`motorcycle_state` reads the paper state off MjData (frame kinematics, the rear contact,
Z-Y-X Euler angles and rates); `motorcycle_failure` is the plant's failure test (MuJoCo's
instability, a forbidden ground contact, the roll limit); `motorcycle_advance` integrates
the inputs into the servos' set-points over the physics steps of a control period
(mj_step by address) and reads the actuator limits at its end. The plant object
(plant.py) runs them from Python; the loop's compiled step runs the same kernels inside
one entry.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from unimoto.harness.plants import failures as fc
from unimoto.harness.plants.base import plant_kernels
from unimoto.harness.plants.forces import Forces, apply_forces
from unimoto.harness.plants.mjcalls import mj_kinematics, mj_step
from unimoto.harness.plants.motorcycle.frame import ground_contact, rolling_radius
from unimoto.harness.plants.road import Ice, apply_ice
from unimoto.models.base import FloatArray
from unimoto.models.kernel import kernel
from unimoto.models.primitives import arcsin, arctan2, tan


class MotorcycleRecord(NamedTuple):
    """What the motorcycle plant's kernels read and write.

    Views of MjData (qpos, qvel, qacc, xpos, xmat, xquat, ctrl, force = actuator_force,
    warning = warning.number); ncon (1,), contact_geom (rows x 2): MjData's contact count
    and contact pairs (harness/plants/contacts.py); unstable: the indices of MuJoCo's
    instability warnings;
    allowed (ngeom,): the geoms that may touch the ground (tyres); frame, rear: body ids;
    dof_root: the free joint's first dof; steer_qpos: the steering hinge's qpos address;
    rear_dof: the rear wheel hinge's dof; steer_dof: the steering hinge's dof;
    act (3,): the drive, steering-position and steering-rate actuators; radius, half_width
    [m]: the rear tyre's; sink [m]: its static penetration; dt [s]: MuJoCo's physics step;
    timestep [s]: the plant's (steps per advance = duration / timestep);
    roll_limit [rad]; bounds (4 x 3): the actuators' force_lo, force_hi, ctrl_lo, ctrl_hi.
    State: sp (3,) = the speed set-point v_sp [m/s], the steering set-point delta_sp [rad]
    and the rolling radius [m] of the last advance; saturated (3,): each actuator at a limit
    at the end of the last advance. forces: the run's pushes and gusts
    (harness/plants/forces.py), applied before each physics step; ice: the road's ice
    patches (harness/plants/road.py), likewise.
    """

    m_addr: int
    d_addr: int
    qpos: FloatArray
    qvel: FloatArray
    qacc: FloatArray
    xpos: FloatArray
    xmat: FloatArray
    xquat: FloatArray
    ctrl: FloatArray
    force: FloatArray
    warning: np.ndarray
    ncon: np.ndarray
    contact_geom: np.ndarray
    unstable: np.ndarray
    allowed: np.ndarray
    frame: int
    rear: int
    dof_root: int
    steer_qpos: int
    rear_dof: int
    steer_dof: int
    act: np.ndarray
    radius: float
    half_width: float
    sink: float
    dt: float
    timestep: float
    roll_limit: float
    bounds: FloatArray
    sp: FloatArray
    saturated: np.ndarray
    forces: Forces
    ice: Ice


@kernel
def motorcycle_state(p: MotorcycleRecord, x: FloatArray, vel: FloatArray) -> None:
    """x (7,) = the paper state (rear contact x, y, heading psi, roll phi, roll rate, speed v
    of the rear contact, steering angle delta); vel (2,) = the planar velocity [m/s] of the
    rear frame's point at the rear contact."""
    R = np.ascontiguousarray(p.xmat[p.frame]).reshape((3, 3))
    centre = p.xpos[p.frame]
    axle = np.empty(3)  # the rear wheel's axle: column 1 of its rotation matrix
    axle[0], axle[1], axle[2] = p.xmat[p.rear, 1], p.xmat[p.rear, 4], p.xmat[p.rear, 7]
    contact = ground_contact(p.xpos[p.rear], axle)
    dr = p.dof_root
    w = R @ np.ascontiguousarray(p.qvel[dr + 3 : dr + 6])  # world angular velocity [rad/s]
    r = contact - centre
    wx, wy, wz = w[0], w[1], w[2]
    spin = np.empty(3)  # omega x r
    spin[0] = wy * r[2] - wz * r[1]
    spin[1] = wz * r[0] - wx * r[2]
    spin[2] = wx * r[1] - wy * r[0]
    v3 = p.qvel[dr : dr + 3] + spin
    psi = arctan2(R[1, 0], R[0, 0])  # heading of the forward axis on the ground
    theta = arcsin(min(max(-R[2, 0], -1.0), 1.0))  # pitch
    phi = arctan2(R[2, 1], R[2, 2])  # roll
    bx, by, bz = p.qvel[dr + 3], p.qvel[dr + 4], p.qvel[dr + 5]  # body-frame rates
    phi_dot = bx + (by * np.sin(phi) + bz * np.cos(phi)) * tan(theta)  # Z-Y-X rates
    x[0], x[1], x[2], x[3] = contact[0], contact[1], psi, phi
    x[4] = phi_dot
    x[5] = v3[0] * np.cos(psi) + v3[1] * np.sin(psi)
    x[6] = p.qpos[p.steer_qpos]
    vel[0], vel[1] = v3[0], v3[1]


@kernel
def motorcycle_failure(p: MotorcycleRecord) -> tuple[int, float]:
    """(failure code, its figure) of harness/plants/failures.py: a non-finite state or
    MuJoCo's instability warnings (the figure: the warning's index), a contact of the last
    physics step between the ground and a geom that is not a tyre (the figure: the geom's
    id), the roll beyond roll_limit (the figure: phi)."""
    for a in (p.qpos, p.qvel):
        for i in range(len(a)):
            if not np.isfinite(a[i]):
                return fc.STATE_NOT_FINITE, math.nan
    for i in p.unstable:
        if p.warning[i] > 0:
            return fc.MUJOCO_WARNING, float(i)
    geoms = p.contact_geom
    for c in range(p.ncon[0]):
        for j in range(2):
            if not p.allowed[geoms[c, j]]:
                return fc.TOUCHED, float(geoms[c, j])
    phi = arctan2(p.xmat[p.frame, 7], p.xmat[p.frame, 8])  # R[2, 1], R[2, 2]
    if abs(phi) > p.roll_limit:
        return fc.ROLL, phi
    return fc.OK, 0.0


@kernel
def motorcycle_advance(p: MotorcycleRecord, u: FloatArray, duration: float) -> None:
    """Hold u = (v_dot [m/s^2], delta_dot [rad/s]) for `duration` [s] of physics steps,
    integrating the set-points: the speed set-point becomes the rear wheel's rate set-point
    through the
    rolling radius at the lean of the start of the call; then mj_kinematics (mj_step leaves
    xpos / xmat at its last step's start) and the actuators' limits."""
    v_dot, delta_dot = u[0], u[1]
    steps = max(1, round(duration / p.timestep))
    phi = arctan2(p.xmat[p.frame, 7], p.xmat[p.frame, 8])
    r_roll = rolling_radius(p.radius, p.half_width, phi) + 0.5 * p.sink
    v_sp, delta_sp = p.sp[0], p.sp[1]
    act, ctrl = p.act, p.ctrl
    for _ in range(steps):
        v_sp += v_dot * p.dt
        delta_sp += delta_dot * p.dt
        ctrl[act[0]] = v_sp / r_roll  # rear wheel rate [rad/s]
        ctrl[act[1]] = delta_sp  # steering angle [rad]
        ctrl[act[2]] = delta_dot  # steering rate [rad/s]
        apply_ice(p.ice)
        apply_forces(p.forces)
        mj_step(p.m_addr, p.d_addr)
    mj_kinematics(p.m_addr, p.d_addr)
    p.sp[0], p.sp[1], p.sp[2] = v_sp, delta_sp, r_roll
    b = p.bounds
    for i in range(3):
        f, c = p.force[act[i]], ctrl[act[i]]
        p.saturated[i] = f <= b[0, i] or f >= b[1, i] or c <= b[2, i] or c >= b[3, i]


@kernel
def motorcycle_poses(p: MotorcycleRecord, pos: FloatArray, quat: FloatArray) -> None:
    """World positions (nbody-1 x 3) and wxyz quaternions (nbody-1 x 4), world left out."""
    pos[:, :] = p.xpos[1:]
    quat[:, :] = p.xquat[1:]


@kernel
def motorcycle_measured_input(p: MotorcycleRecord, out: FloatArray) -> None:
    """out (2,) = (v_dot [m/s^2], delta_dot [rad/s]): the rear wheel's angular acceleration
    times its rolling radius, and the steering hinge's rate."""
    out[0] = p.qacc[p.rear_dof] * p.sp[2]
    out[1] = p.qvel[p.steer_dof]


@kernel
def motorcycle_at_limit(p: MotorcycleRecord, out: np.ndarray) -> bool:
    """(v_dot, delta_dot): the drive servo, and either steering servo, at a limit."""
    out[0] = p.saturated[0]
    out[1] = p.saturated[1] or p.saturated[2]
    return True


plant_kernels(
    MotorcycleRecord,
    at_limit=motorcycle_at_limit,
    state=motorcycle_state,
    failure=motorcycle_failure,
    advance=motorcycle_advance,
    poses=motorcycle_poses,
    measured_input=motorcycle_measured_input,
)
