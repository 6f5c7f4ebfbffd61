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

from pathlib import Path

import mujoco
import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.harness.plants.base import PlantFailure
from unimoto.harness.plants.geometry import body_names, visual_geoms
from unimoto.harness.plants.health import instability, route_warnings
from unimoto.harness.plants.limits import ActuatorLimits
from unimoto.harness.shipped import mjcf_path
from unimoto.models.base import FloatArray, Model, wrap_angle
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


def yaw_of_quat(q: FloatArray) -> float:
    """Heading [rad] of a body with wxyz quaternion q (4,): the angle of its x axis in the plane.

    atan2(R10, R00) with R the rotation matrix of q; exact for R = Rz(theta) Ry Rx.
    """
    w, x, y, z = q
    return float(np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z)))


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


def rate_limit(current: FloatArray, target: FloatArray, max_step: float) -> FloatArray:
    """Move `current` towards `target` by at most max_step per entry; lands on target exactly."""
    diff = target - current
    return np.where(np.abs(diff) <= max_step, target, current + np.sign(diff) * max_step)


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
    ) -> None:
        if timestep <= 0.0:
            raise ValueError(f"timestep must be positive, got {timestep}")
        if mass_scale <= 0.0:
            raise ValueError(f"mass_scale must be positive, got {mass_scale}")
        if wheel_accel_limit <= 0.0:
            raise ValueError(f"wheel_accel_limit must be positive, got {wheel_accel_limit}")
        path = Path(xml_path) if xml_path is not None else mjcf_path("unicycle.xml")
        route_warnings()
        m = mujoco.MjModel.from_xml_path(str(path))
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

        self._rest_height, self._rest_tilt = self._settle()
        self._cmd = np.zeros(2)  # wheel-speed commands now on the servos [rad/s]
        self._limited = False  # a wheel at its rate, speed or torque limit (last advance)
        self._limits = ActuatorLimits.of(m, self._act)
        self._theta = 0.0  # unwrapped heading [rad]
        self._failure: PlantFailure | None = None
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
        self._cmd = wheel_speeds(u0, radius=self.wheel_radius, track=self.track)
        d.qvel[self._wheel_dof] = self._cmd
        d.ctrl[self._act] = self._cmd
        mujoco.mj_forward(m, d)
        self._theta = theta
        self._failure = None

    def _unwrap_heading(self) -> None:
        q = self._d.qpos[self._qpos0 + 3 : self._qpos0 + 7]
        self._theta += float(wrap_angle(yaw_of_quat(q) - self._theta))

    def advance(self, u: FloatArray, duration: float) -> None:
        """Drive the wheel servos towards the speeds of u = (v, omega) for `duration` [s]."""
        u = np.asarray(u, dtype=np.float64)
        if not np.all(np.isfinite(u)):
            self._failure = PlantFailure("diverged", f"input is not finite: {u}")
            return
        m, d = self._m, self._d
        target = wheel_speeds(u, radius=self.wheel_radius, track=self.track)
        max_step = self.wheel_accel_limit * self.timestep
        steps = max(1, round(duration / self.timestep))
        done = 0
        while done < steps:
            if not np.array_equal(self._cmd, target):
                self._cmd = rate_limit(self._cmd, target, max_step)
                d.ctrl[self._act] = self._cmd
                mujoco.mj_step(m, d)
                done += 1
            else:
                chunk = min(steps - done, _UNWRAP_STEPS)
                mujoco.mj_step(m, d, chunk)
                done += chunk
            self._unwrap_heading()
        # Still rate-limited at the period's end, or a servo at its speed / torque range.
        self._limited = not np.array_equal(self._cmd, target) or bool(
            self._limits.saturated(d).any()
        )

    def state(self) -> FloatArray:
        """(x [m], y [m], theta [rad]) of the axle centre; theta unwrapped (continuous)."""
        i = self._qpos0
        return np.array([self._d.qpos[i], self._d.qpos[i + 1], self._theta])

    def planar_velocity(self) -> FloatArray:
        """(x_dot, y_dot) [m/s] of the axle centre (the free joint's world linear velocity)."""
        j = self._qvel0
        return np.array(self._d.qvel[j : j + 2])

    def measured_input(self) -> FloatArray:
        """(v [m/s], omega [rad/s]) as the robot's sensors see them: v from the wheel
        encoders, r (w_left + w_right) / 2, which includes the tyres' creep, and omega
        from a yaw-rate gyro on the chassis (its angular velocity about the world z)."""
        d = self._d
        w_left, w_right = d.qvel[self._wheel_dof]
        j, i = self._qvel0, self._qpos0
        w_body = d.qvel[j + 3 : j + 6]  # the free joint's angular velocity, body frame
        omega = float((quat_to_mat(d.qpos[i + 3 : i + 7]) @ w_body)[2])
        return np.array([0.5 * self.wheel_radius * (w_left + w_right), omega])

    def failure(self) -> PlantFailure | None:
        if self._failure is not None:
            return self._failure
        d = self._d
        unstable = instability(d)
        if unstable is not None:
            return unstable
        _, x_, y_, _ = d.qpos[self._qpos0 + 3 : self._qpos0 + 7]
        up = 1.0 - 2.0 * (x_ * x_ + y_ * y_)  # world z of the chassis z axis
        tilt = float(np.arccos(min(max(up, -1.0), 1.0)))  # np.clip's value, without its cost
        if tilt > _MAX_TILT:
            return PlantFailure(
                "fell", f"chassis tilted {tilt:.2f} rad > {_MAX_TILT} rad (tipped over)"
            )
        return None

    def at_limit(self) -> np.ndarray | None:
        """(v, omega) both flagged when a wheel was at a limit at the end of the last advance
        (each wheel serves both inputs)."""
        return np.array([self._limited, self._limited])

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        """World positions (nbody x 3) and wxyz quaternions (nbody x 4) of `body_names`."""
        # mj_step leaves xpos / xquat at the state before its last integration: refresh them.
        mujoco.mj_kinematics(self._m, self._d)
        return np.array(self._d.xpos[1:]), np.array(self._d.xquat[1:])
