"""The MuJoCo unicycle-type robot: the true plant of Sects. 7.2 / 7.3.

A differential-drive robot (assets/mjcf/unicycle.xml) plays the unicycle of eq. 7.1. It
reports the paper state (x, y, theta) of the centre of its wheel axle and takes the paper
input (v, omega), which it turns into wheel-speed commands for two velocity servos:

  omega_left  = (v - omega * track / 2) / r,   omega_right = (v + omega * track / 2) / r.

The commands are rate-limited (measured: a step to full speed spins the wheels). The
model is compiled once per plant; `reset` restores a state on the same MjData, so one
plant object runs many scenarios.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.harness.plants import failures as fc
from unimoto.harness.plants.base import PlantFailure, plant_kernels
from unimoto.harness.plants.forces import Forces, apply_forces, no_forces
from unimoto.harness.plants.geometry import body_names, visual_geoms
from unimoto.harness.plants.health import UNSTABLE_INDICES, route_warnings
from unimoto.harness.plants.limits import ActuatorLimits
from unimoto.harness.plants.mjcalls import mj_kinematics, mj_step, mju_quat2Mat
from unimoto.harness.plants.road import (
    Ice,
    RoadGeom,
    add_road,
    apply_ice,
    ice_record,
    switched_off,
)
from unimoto.harness.shipped import mjcf_path
from unimoto.models.base import FloatArray, Model
from unimoto.models.kernel import Backend, entry, kernel
from unimoto.models.linalg import alive
from unimoto.models.primitives import arctan2
from unimoto.models.unicycle import unicycle_model

_SETTLE_S = 1.0  # [s] of standing still that finds the resting height and tilt
_UNWRAP_STEPS = 50  # physics steps between heading unwraps (|omega| < pi / (50 dt) rad/s)
_MAX_TILT = 0.5  # [rad] chassis tilt from upright that counts as tipped over


# --- pure functions -----------------------------------------------------------------------


def wheel_speeds(u: FloatArray, *, radius: float, track: float) -> FloatArray:
    """Differential-drive inverse kinematics: (v [m/s], omega [rad/s]) -> (2,) wheel speeds.

    Returns (omega_left, omega_right) [rad/s] = ((v - omega b/2) / r, (v + omega b/2) / r),
    b the track, r the wheel radius; rolling without slip gives eq. 7.1's v and omega.
    """
    v, w = float(u[0]), float(u[1])
    half = 0.5 * track * w
    return np.array([(v - half) / radius, (v + half) / radius])


@kernel
def yaw(w: float, x: float, y: float, z: float) -> float:
    """Heading [rad] of a body with wxyz quaternion (w, x, y, z): the angle of its x axis in
    the plane, atan2(R10, R00) with R the rotation matrix; exact for R = Rz(theta) Ry Rx."""
    return arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def yaw_of_quat(q: FloatArray) -> float:
    """`yaw` of a wxyz quaternion (4,)."""
    return float(yaw(float(q[0]), float(q[1]), float(q[2]), float(q[3])))


@kernel
def wrap(a: float) -> float:
    """An angle wrapped to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def yaw_quat(theta: float) -> FloatArray:
    """wxyz quaternion (4,) of a rotation by theta [rad] about the world z axis."""
    return np.array([np.cos(0.5 * theta), 0.0, 0.0, np.sin(0.5 * theta)])


def quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product a * b of wxyz quaternions (4,)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_to_mat(q: FloatArray) -> FloatArray:
    """Rotation matrix (3 x 3), body to world, of a unit wxyz quaternion (4,)."""
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64))
    return m.reshape(3, 3)


@kernel
def rate_limit(current: FloatArray, target: FloatArray, max_step: float) -> FloatArray:
    """Move `current` towards `target` by at most max_step per entry; lands on target exactly."""
    out = current.copy()
    for i in range(len(current)):
        diff = target[i] - current[i]
        out[i] = target[i] if abs(diff) <= max_step else current[i] + np.sign(diff) * max_step
    return out


# --- the plant's step: kernels over its record ---------------------------------------------


class UnicycleRecord(NamedTuple):
    """What the unicycle plant's kernels read and write: views of its MjData, its indices and
    constants, and its own state (the arrays of length 1 or 2 at the end, updated in place).

    i0 / j0: the free joint's qpos / dof address; act: the two drive actuators (left,
    right); radius, track [m]; max_step: the largest change of a wheel-speed command a
    physics step [rad/s]; unwrap_steps: physics steps between heading unwraps; max_tilt
    [rad]; bounds (4 x 2): the drives' force_lo, force_hi, ctrl_lo, ctrl_hi.
    cmd (2,): the wheel-speed commands on the servos [rad/s]; theta (1,): the unwrapped
    heading [rad]; limited (1,): a wheel at a limit at the end of the last advance;
    bad_input (1,): the last advance was given a non-finite input (a latched failure).
    forces: the run's pushes and gusts (harness/plants/forces.py), applied before each
    physics step; ice: the road's ice patches (harness/plants/road.py), likewise.
    """

    m_addr: int
    d_addr: int
    qpos: FloatArray
    qvel: FloatArray
    xpos: FloatArray
    xquat: FloatArray
    ctrl: FloatArray
    force: FloatArray
    warning: np.ndarray
    unstable: np.ndarray
    i0: int
    j0: int
    wheel_dof: np.ndarray
    act: np.ndarray
    radius: float
    track: float
    max_step: float
    unwrap_steps: int
    max_tilt: float
    timestep: float
    bounds: FloatArray
    cmd: FloatArray
    theta: FloatArray
    limited: np.ndarray
    bad_input: np.ndarray
    forces: Forces
    ice: Ice


@kernel
def unicycle_state(p: UnicycleRecord, x: FloatArray, vel: FloatArray) -> None:
    """x (3,) = (x [m], y [m], theta [rad]) of the axle centre, theta unwrapped; vel (2,) =
    (x_dot, y_dot) [m/s] of the axle centre (the free joint's world linear velocity)."""
    x[0] = p.qpos[p.i0]
    x[1] = p.qpos[p.i0 + 1]
    x[2] = p.theta[0]
    vel[0] = p.qvel[p.j0]
    vel[1] = p.qvel[p.j0 + 1]


@kernel
def unicycle_failure(p: UnicycleRecord) -> tuple[int, float]:
    """(failure code, its figure) of harness/plants/failures.py: a non-finite input given to
    the last advance, a non-finite state, MuJoCo's instability warnings (the figure: the
    warning's index), the chassis tilted beyond max_tilt (the figure: the tilt [rad]). The
    robot has no forbidden contacts."""
    if p.bad_input[0]:
        return fc.INPUT_NOT_FINITE, math.nan
    for a in (p.qpos, p.qvel):
        for i in range(len(a)):
            if not np.isfinite(a[i]):
                return fc.STATE_NOT_FINITE, math.nan
    for i in p.unstable:
        if p.warning[i] > 0:
            return fc.MUJOCO_WARNING, float(i)
    qx, qy = p.qpos[p.i0 + 4], p.qpos[p.i0 + 5]
    up = 1.0 - 2.0 * (qx * qx + qy * qy)  # world z of the chassis z axis
    tilt = math.acos(min(max(up, -1.0), 1.0))
    if tilt > p.max_tilt:
        return fc.TILTED, tilt
    return fc.OK, 0.0


@kernel
def unicycle_advance(p: UnicycleRecord, u: FloatArray, duration: float) -> None:
    """Drive the wheel servos towards the speeds of u = (v [m/s], omega [rad/s]) for
    `duration` [s] of physics steps: the commands rate-limited by max_step a step, mj_step,
    the heading
    unwrapped after each stretch; then whether a wheel is at a limit (still rate-limited, or
    at its force or control range). A non-finite input latches `bad_input` and steps nothing.
    """
    v, w = u[0], u[1]
    if not (np.isfinite(v) and np.isfinite(w)):
        p.bad_input[0] = True
        return
    steps = max(1, round(duration / p.timestep))
    half = 0.5 * p.track * w
    targets = np.empty(2)  # left, right [rad/s]
    targets[0], targets[1] = (v - half) / p.radius, (v + half) / p.radius
    cmd, ctrl, act, qpos, i0 = p.cmd, p.ctrl, p.act, p.qpos, p.i0
    done = 0
    while done < steps:
        if cmd[0] != targets[0] or cmd[1] != targets[1]:
            cmd[:] = rate_limit(cmd, targets, p.max_step)
            ctrl[act[0]] = cmd[0]
            ctrl[act[1]] = cmd[1]
            apply_ice(p.ice)
            apply_forces(p.forces)
            mj_step(p.m_addr, p.d_addr)
            done += 1
        else:
            chunk = min(steps - done, p.unwrap_steps)
            for _ in range(chunk):
                apply_ice(p.ice)
                apply_forces(p.forces)
                mj_step(p.m_addr, p.d_addr)
            done += chunk
        heading = yaw(qpos[i0 + 3], qpos[i0 + 4], qpos[i0 + 5], qpos[i0 + 6])
        p.theta[0] = p.theta[0] + wrap(heading - p.theta[0])
    limited = cmd[0] != targets[0] or cmd[1] != targets[1]
    for i in range(2):
        f, c = p.force[act[i]], ctrl[act[i]]
        b = p.bounds
        if f <= b[0, i] or f >= b[1, i] or c <= b[2, i] or c >= b[3, i]:
            limited = True
    p.limited[0] = limited


@kernel
def unicycle_poses(p: UnicycleRecord, pos: FloatArray, quat: FloatArray) -> None:
    """World positions (nbody-1 x 3) and wxyz quaternions (nbody-1 x 4) of the bodies (the
    world left out), after mj_kinematics (mj_step leaves xpos / xquat at its last step's
    start)."""
    mj_kinematics(p.m_addr, p.d_addr)
    pos[:, :] = p.xpos[1:]
    quat[:, :] = p.xquat[1:]


@kernel
def unicycle_measured_input(p: UnicycleRecord, out: FloatArray) -> None:
    """out (2,) = (v [m/s], omega [rad/s]) as the robot's sensors see them: v from the wheel
    encoders, r (w_left + w_right) / 2, which includes the tyres' creep, and omega from a
    yaw-rate gyro on the chassis (its angular velocity about the world z)."""
    R = np.empty(9)
    q = np.ascontiguousarray(p.qpos[p.i0 + 3 : p.i0 + 7])
    mju_quat2Mat(R.ctypes.data, q.ctypes.data)
    alive(q, R, R)
    j = p.j0
    out[0] = 0.5 * p.radius * (p.qvel[p.wheel_dof[0]] + p.qvel[p.wheel_dof[1]])
    out[1] = R[6] * p.qvel[j + 3] + R[7] * p.qvel[j + 4] + R[8] * p.qvel[j + 5]


# --- the plant ----------------------------------------------------------------------------


class MujocoUnicyclePlant:
    """The differential-drive robot in MuJoCo, seen through the paper's unicycle state.

    Keyword options:
      timestep: physics step [s].
      mass_scale: multiplies every body's mass and inertia (true mass / nominal mass, the
        seed's Table 7.4).
      xml_path: the MJCF file (default: assets/mjcf/unicycle.xml of this repository).
      wheel_accel_limit: largest change of a wheel-speed command [rad/s^2] (rate limit).
    """

    def __init__(
        self,
        *,
        timestep: float = 0.001,
        mass_scale: float = 1.0,
        xml_path: str | Path | None = None,
        wheel_accel_limit: float = 40.0,
        road: Sequence[RoadGeom] = (),
    ) -> None:
        if timestep <= 0.0:
            raise ValueError(f"timestep must be positive, got {timestep}")
        if mass_scale <= 0.0:
            raise ValueError(f"mass_scale must be positive, got {mass_scale}")
        if wheel_accel_limit <= 0.0:
            raise ValueError(f"wheel_accel_limit must be positive, got {wheel_accel_limit}")
        path = Path(xml_path) if xml_path is not None else mjcf_path("unicycle.xml")
        route_warnings()
        spec = mujoco.MjSpec.from_file(str(path))
        add_road(spec, road)
        m = spec.compile()
        m.opt.timestep = timestep
        # A blow-up must show as a non-finite state, not as a silent reset to qpos0.
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        if mass_scale != 1.0:
            m.body_mass[:] *= mass_scale
            m.body_inertia[:] *= mass_scale
        self._m = m
        self._d = mujoco.MjData(m)
        mujoco.mj_setConst(m, self._d)  # derived quantities after the mass change

        self.model: Model = unicycle_model()
        self.timestep = timestep
        self.mass_scale = mass_scale
        self.wheel_accel_limit = wheel_accel_limit
        self.body_names: tuple[str, ...] = body_names(m)
        self.geoms: list[GeomVisual] = visual_geoms(m)

        def jnt(name: str) -> int:
            return int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name))

        root = jnt("root")
        self._qpos0 = int(m.jnt_qposadr[root])  # free joint: pos (3), quat wxyz (4)
        self._qvel0 = int(m.jnt_dofadr[root])  # free joint: world lin. vel (3), local ang. vel (3)
        self._wheel_qpos = np.array([m.jnt_qposadr[jnt(f"wheel_{s}")] for s in ("left", "right")])
        self._wheel_dof = np.array([m.jnt_dofadr[jnt(f"wheel_{s}")] for s in ("left", "right")])
        self._act = np.array(
            [
                mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"drive_{s}")
                for s in ("left", "right")
            ]
        )
        tyre = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "tyre_left"))
        self.wheel_radius = float(m.geom_size[tyre][0])  # [m]
        left = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "wheel_left"))
        right = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "wheel_right"))
        self.track = float(m.body_pos[left][1] - m.body_pos[right][1])  # [m]

        with switched_off(m):  # the rest pose at the origin, whatever the road there
            self._rest_height, self._rest_tilt = self._settle()
        self._limits = ActuatorLimits.of(m, self._act)
        self.backend: Backend = "compiled"
        d, lim = self._d, self._limits
        self.record = UnicycleRecord(
            m_addr=m._address,
            d_addr=d._address,
            qpos=d.qpos,
            qvel=d.qvel,
            xpos=d.xpos,
            xquat=d.xquat,
            ctrl=d.ctrl,
            force=d.actuator_force,
            warning=d.warning.number,
            unstable=np.array(UNSTABLE_INDICES, dtype=np.int64),
            i0=self._qpos0,
            j0=self._qvel0,
            wheel_dof=self._wheel_dof.astype(np.int64),
            act=self._act.astype(np.int64),
            radius=self.wheel_radius,
            track=self.track,
            max_step=self.wheel_accel_limit * timestep,
            unwrap_steps=_UNWRAP_STEPS,
            max_tilt=_MAX_TILT,
            timestep=timestep,
            bounds=np.array([lim.force_lo, lim.force_hi, lim.ctrl_lo, lim.ctrl_hi]),
            cmd=np.zeros(2),
            theta=np.zeros(1),
            limited=np.zeros(1, dtype=np.bool_),
            bad_input=np.zeros(1, dtype=np.bool_),
            forces=no_forces(d.xfrc_applied),
            ice=ice_record(m, d, road, ("tyre_left", "tyre_right")),
        )
        self.reset(np.zeros(3), np.zeros(2))

    @property
    def total_mass(self) -> float:
        """Sum of the body masses [kg]."""
        return float(self._m.body_mass.sum())

    @property
    def mj_model(self) -> mujoco.MjModel:
        return self._m

    @property
    def mj_data(self) -> mujoco.MjData:
        return self._d

    @property
    def time(self) -> float:
        return float(self._d.time)

    def _settle(self) -> tuple[float, FloatArray]:
        """Stand still for _SETTLE_S seconds; return the axle height [m] and tilt (wxyz, no yaw)."""
        d = mujoco.MjData(self._m)
        d.qpos[self._qpos0 + 2] = self.wheel_radius
        mujoco.mj_step(self._m, d, max(1, round(_SETTLE_S / self.timestep)))
        q = np.array(d.qpos[self._qpos0 + 3 : self._qpos0 + 7])
        tilt = quat_mul(yaw_quat(-yaw_of_quat(q)), q)
        return float(d.qpos[self._qpos0 + 2]), tilt / np.linalg.norm(tilt)

    def reset(self, x0: FloatArray, u0: FloatArray) -> None:
        """Rest at paper state x0 = (x, y, theta), rolling as u0 = (v, omega) makes it roll."""
        m, d = self._m, self._d
        x, y, theta = (float(c) for c in x0)
        mujoco.mj_resetData(m, d)
        q = quat_mul(yaw_quat(theta), self._rest_tilt)
        i, j = self._qpos0, self._qvel0
        d.qpos[i : i + 3] = (x, y, self._rest_height)
        d.qpos[i + 3 : i + 7] = q
        d.qpos[self._wheel_qpos] = 0.0
        v, w = float(u0[0]), float(u0[1])
        d.qvel[j : j + 3] = (v * np.cos(theta), v * np.sin(theta), 0.0)
        d.qvel[j + 3 : j + 6] = quat_to_mat(q).T @ np.array([0.0, 0.0, w])  # body frame
        rec = self.record
        rec.cmd[:] = wheel_speeds(u0, radius=self.wheel_radius, track=self.track)
        d.qvel[self._wheel_dof] = rec.cmd
        d.ctrl[self._act] = rec.cmd
        mujoco.mj_forward(m, d)
        rec.theta[0] = theta
        rec.limited[0] = False
        rec.bad_input[0] = False

    def advance(self, u: FloatArray, duration: float) -> None:
        """Drive the wheel servos towards the speeds of u = (v, omega) for `duration` [s]."""
        ADVANCE.run(self.backend)(self.record, np.asarray(u, dtype=np.float64), float(duration))

    def state(self) -> FloatArray:
        """(x [m], y [m], theta [rad]) of the axle centre; theta unwrapped (continuous)."""
        x, vel = np.empty(3), np.empty(2)
        STATE.run(self.backend)(self.record, x, vel)
        return x

    def planar_velocity(self) -> FloatArray:
        """(x_dot, y_dot) [m/s] of the axle centre (the free joint's world linear velocity)."""
        x, vel = np.empty(3), np.empty(2)
        STATE.run(self.backend)(self.record, x, vel)
        return vel

    def measured_input(self) -> FloatArray:
        """(v [m/s], omega [rad/s]) as the robot's sensors see them (`unicycle_measured_input`)."""
        out = np.empty(2)
        MEASURED_INPUT.run(self.backend)(self.record, out)
        return out

    def failure(self) -> PlantFailure | None:
        code, figure = FAILURE.run(self.backend)(self.record)
        return fc.plant_failure(int(code), float(figure), max_tilt=_MAX_TILT)

    def input_bounds(self) -> tuple[FloatArray, FloatArray]:
        """(lo, hi) of (v [m/s], omega [rad/s]) each alone (the other zero) at the wheel
        servos' control range (`ctrlrange`, wheel speed [rad/s]; +-inf where a servo has
        none): v = r (w_l + w_r) / 2, omega = r (w_r - w_l) / track. Together they share
        the range: MuJoCo clips each wheel's command to it."""
        m, act = self._m, self._act
        lim = np.asarray(m.actuator_ctrllimited)[act].astype(bool)
        rng = np.asarray(m.actuator_ctrlrange, dtype=np.float64)[act]
        w = float(np.min(np.where(lim, np.minimum(-rng[:, 0], rng[:, 1]), np.inf)))
        hi = np.array([self.wheel_radius * w, 2.0 * self.wheel_radius * w / self.track])
        return -hi, hi

    def at_limit(self) -> np.ndarray | None:
        """(v, omega) both flagged when a wheel was at a limit at the end of the last advance
        (each wheel serves both inputs)."""
        limited = bool(self.record.limited[0])
        return np.array([limited, limited])

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        """World positions (nbody - 1 x 3) and wxyz quaternions (nbody - 1 x 4) of
        `body_names`."""
        nb = len(self.body_names)
        pos, quat = np.empty((nb, 3)), np.empty((nb, 4))
        POSES.run(self.backend)(self.record, pos, quat)
        return pos, quat


ADVANCE = entry(unicycle_advance)
STATE = entry(unicycle_state)
FAILURE = entry(unicycle_failure)
POSES = entry(unicycle_poses)
MEASURED_INPUT = entry(unicycle_measured_input)


@kernel
def unicycle_at_limit(p: UnicycleRecord, out: np.ndarray) -> bool:
    """(v, omega) both flagged when a wheel was at a limit (each wheel serves both)."""
    out[0] = p.limited[0]
    out[1] = p.limited[0]
    return True


plant_kernels(
    UnicycleRecord,
    at_limit=unicycle_at_limit,
    state=unicycle_state,
    failure=unicycle_failure,
    advance=unicycle_advance,
    poses=unicycle_poses,
    measured_input=unicycle_measured_input,
)
