"""The MuJoCo motorcycle plant: assets/mjcf/motorcycle.xml as the true riderless motorcycle.

The plant reports the state of the paper's 7-state model (models/motorcycle.py):
x, y of the rear tyre's contact point, the heading psi of the rear frame, its roll phi
(positive leaning right: right-hand rotation about the forward axis) and roll rate, the
forward speed v of the rear contact, and the steering hinge angle delta (positive left).
It takes the model's inputs (u1 = v_dot, u2 = delta_dot) and integrates them into servo
set-points: a speed set-point for the rear wheel's velocity servo and a steering-angle
set-point for the steering position servo (plus u2 itself as the steering-rate set-point).

Building one: `compile_vehicle` (the spec, mass scale, payload) and `identify` (the model's
parameters, read off the nominal build) come before the plant object exists.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.harness.plants.base import ROLL_LIMIT_RAD, PlantFailure
from unimoto.harness.plants.geometry import body_names, visual_geoms
from unimoto.harness.plants.health import instability, route_warnings
from unimoto.harness.plants.limits import ActuatorLimits
from unimoto.harness.plants.motorcycle.frame import (
    ground_contact,
    roll,
    rolling_radius,
    yaw_pitch_roll,
)
from unimoto.harness.plants.motorcycle.identify import (
    Identity,
    identify,
    measure_params,
    static_sink,
)
from unimoto.harness.plants.motorcycle.pose import solve_pitch
from unimoto.harness.plants.motorcycle.spec import Parts, add_payload, build_spec
from unimoto.harness.shipped import mjcf_path
from unimoto.models.base import FloatArray
from unimoto.models.motorcycle import MotorcycleParams, motorcycle_model


def compile_vehicle(
    *,
    timestep: float,
    mass_scale: float,
    trail: float,
    head_angle: float,
    payload_kg: float,
    payload_pos: tuple[float, float, float],
    xml_path: str | Path | None = None,
) -> tuple[mujoco.MjModel, Identity]:
    """The compiled vehicle as built (masses scaled, payload on) and the Identity of its
    nominal build (mass scale 1, no payload: what the controller's model may know)."""
    spec = build_spec(
        Path(xml_path) if xml_path else mjcf_path("motorcycle.xml"),
        timestep=timestep,
        trail=trail,
        head_angle=head_angle,
    )
    if payload_kg > 0.0:
        add_payload(spec, payload_kg, payload_pos)
    m = spec.compile()
    scratch = mujoco.MjData(m)
    # The nominal model is measured without the payload: its mass is zero until then.
    payload = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "payload"))
    if payload >= 0:
        load = (float(m.body_mass[payload]), m.body_inertia[payload].copy())
        m.body_mass[payload], m.body_inertia[payload] = 0.0, 0.0
        mujoco.mj_setConst(m, scratch)
    nominal = identify(m, Parts.of(m))
    if mass_scale != 1.0:
        # Uniform scaling keeps every CoM, hence b and h; setConst refreshes the derived
        # quantities (subtree masses, constraint weights).
        m.body_mass[1:] *= mass_scale
        m.body_inertia[1:] *= mass_scale
        mujoco.mj_setConst(m, scratch)
    if payload >= 0:
        m.body_mass[payload], m.body_inertia[payload] = load
        mujoco.mj_setConst(m, scratch)
    return m, nominal


class MujocoMotorcyclePlant:
    """The riderless motorcycle in MuJoCo, seen through the paper model's state (Plant).

    Attributes:
      params: nominal MotorcycleParams (p, b, h, g) measured on the compiled model at
        mass_scale 1 without payload (`identify.Identity.params`).
      model: motorcycle_model(params), the paper model whose state this plant reports.
      gyro_kappa / crown_kappa: the opt-in model terms of the nominal build
        (`identify.Identity`; `params` keeps kappa = 0).
      true_params: p, b, h, g measured on the vehicle as built, payload included (the
        controller never sees them).
      mjmodel / mjdata: the compiled MuJoCo model (masses scaled, payload on) and its data.

    payload_kg > 0 welds a cube of that mass to the frame at payload_pos (`add_payload`):
    it raises and moves the centre of mass, which a uniform mass_scale never does.
    """

    def __init__(
        self,
        *,
        timestep: float = 0.001,
        mass_scale: float = 1.0,
        trail: float = 0.0,  # [m]
        head_angle: float = 0.0,  # [rad] steering-axis tilt from vertical
        payload_kg: float = 0.0,
        payload_pos: tuple[float, float, float] = (0.35, 0.0, 0.6),  # [m], frame coordinates
        xml_path: str | Path | None = None,
    ) -> None:
        if timestep <= 0.0 or mass_scale <= 0.0:
            raise ValueError("timestep and mass_scale must be positive")
        if payload_kg < 0.0:
            raise ValueError("payload_kg must not be negative")
        route_warnings()
        m, nominal = compile_vehicle(
            timestep=timestep,
            mass_scale=mass_scale,
            trail=trail,
            head_angle=head_angle,
            payload_kg=payload_kg,
            payload_pos=payload_pos,
            xml_path=xml_path,
        )
        self.mjmodel = m
        self.mjdata = mujoco.MjData(m)
        self.timestep = timestep
        self.mass_scale = mass_scale
        self._parts = parts = Parts.of(m)
        # The servos behind (v_dot, delta_dot): drive; steering position and rate.
        self._limits = ActuatorLimits.of(
            m, np.array([parts.act_drive, parts.act_steer, parts.act_rate])
        )
        self.params: MotorcycleParams = nominal.params
        self.model = motorcycle_model(nominal.params)
        self.gyro_kappa = nominal.gyro_kappa
        self.crown_kappa = nominal.crown_kappa
        # The vehicle as built (payload and mass scale included): what the model does not know.
        self.true_params = measure_params(m, parts)
        self._sink = static_sink(m, parts)
        self._r = float(m.geom_size[parts.rear_tyre, 0])  # rear tyre radius [m]
        self._w = float(m.geom_size[parts.rear_tyre, 1])  # rear tyre half-width [m]
        self._pitch0 = 0.0  # frame pitch set by the last reset [rad]
        self._r_roll = self._r  # rear rolling radius [m], see _update_rolling_radius
        self._v_sp = 0.0  # rear contact speed set-point [m/s]
        self._delta_sp = 0.0  # steering angle set-point [rad]
        self._touch: str | None = None
        self._kinematics: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self._scratch = (np.empty((2, 1)), np.empty((0, 0)))  # advance's, see _buffers
        # The compiled twins of state() and advance() (harness/plants/compiled/motorcycle.py)
        # run when the compiled path is on at reset(); their outputs and MjData's arrays.
        self._kernels = False
        self._acts = np.array([parts.act_drive, parts.act_steer, parts.act_rate], dtype=np.int64)
        self._x_buf, self._vel_buf = np.empty(7), np.empty(2)
        self._fresh = False  # _x_buf / _vel_buf hold the present state
        lim = self._limits  # the advance kernel's at-limit test: the same bounds
        self._bounds = np.array([lim.force_lo, lim.force_hi, lim.ctrl_lo, lim.ctrl_hi])
        self._sat = np.zeros(3, dtype=bool)
        self._sat_fresh = False  # _sat holds the at-limit flags of the present state
        self.body_names: tuple[str, ...] = body_names(m)
        self.geoms: list[GeomVisual] = visual_geoms(m)
        self.reset(np.zeros(7), np.zeros(2))

    @property
    def compiled(self) -> bool:
        """Whether state() and advance() run their compiled twins (set at reset())."""
        return self._kernels

    # -- Plant protocol

    @property
    def time(self) -> float:
        return float(self.mjdata.time)

    def reset(self, x0: FloatArray, u0: FloatArray) -> None:
        """Place the bike at paper state x0 (7,), steering at rate u0[1], tyres on the ground.

        The rear contact is put at (x, y) and the frame at heading psi and roll phi; the frame's
        pitch is solved so that the front tyre rests on the ground as the rear one does (it is
        zero unless the bike is both leaned and steered, or the steering axis is tilted). The
        rear contact rolls at v, the frame rolls over at phi_dot and yaws at the rate that lets
        the front tyre roll without side slip (close to v tan(delta) / p, eq. 7.68), and each
        wheel spins so that its contact point is still.
        """
        m, d = self.mjmodel, self.mjdata
        x, y, psi, phi, phi_dot, v, delta = (float(s) for s in np.asarray(x0, dtype=np.float64))
        delta_dot = float(np.asarray(u0, dtype=np.float64)[1])
        mujoco.mj_resetData(m, d)
        d.qpos[self._parts.qpos["steer"]] = delta
        contact = np.array([x, y, 0.0])
        theta = solve_pitch(
            m, d, self._parts, contact, psi, phi, sink=self._sink
        )  # leaves the bike placed at theta
        mujoco.mj_comPos(m, d)  # for the Jacobians below
        R = d.xmat[self._parts.frame].reshape(3, 3).copy()
        centre = d.xpos[self._parts.frame].copy()
        # Z-Y-X Euler rates -> world angular velocity, with theta_dot = 0 [rad/s].
        heading = np.array([np.cos(psi), np.sin(psi), 0.0])
        roll_axis = R[:, 0]  # Rz(psi) Ry(theta) e_x
        axle = R[:, 1]
        rolling = np.array([axle[1], -axle[0], 0.0])  # rear tyre's rolling direction
        rolling *= 1.0 / np.dot(rolling, heading)  # scaled so that its heading part is 1
        d.qvel[self._parts.dof["steer"]] = delta_dot
        self._set_frame_velocity(centre, contact, R, v * rolling, 0.0, phi_dot, roll_axis)
        # Yaw rate: the front contact's side velocity is affine in psi_dot; solve it to zero.
        front = self._parts.front
        a_f = d.xmat[front].reshape(3, 3)[:, 1]
        side = np.array([a_f[0], a_f[1], 0.0])
        point = ground_contact(d.xpos[front], a_f)
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jacp, None, point, front)
        s0 = float(np.dot(jacp @ d.qvel, side))
        self._set_frame_velocity(centre, contact, R, v * rolling, 1.0, phi_dot, roll_axis)
        s1 = float(np.dot(jacp @ d.qvel, side))
        psi_dot = -s0 / (s1 - s0) if s1 != s0 else v * np.tan(delta) / self.params.p
        self._set_frame_velocity(centre, contact, R, v * rolling, psi_dot, phi_dot, roll_axis)
        # Wheel spins: the material point of each tyre at its contact has zero velocity.
        for body, joint in ((self._parts.rear, "rear_wheel"), (self._parts.front, "front_wheel")):
            d.qvel[self._parts.dof[joint]] = self._no_slip_spin(body)
        self._v_sp = v
        self._delta_sp = delta
        self._update_rolling_radius()
        self._set_ctrl(delta_dot)
        self._touch = None
        self._pitch0 = theta
        mujoco.mj_forward(m, d)
        self._kinematics = None
        self._fresh = self._sat_fresh = False
        self._kernels = _kernels_enabled()

    def _set_frame_velocity(
        self,
        centre: FloatArray,
        contact: FloatArray,
        R: FloatArray,
        v_contact: FloatArray,
        psi_dot: float,
        phi_dot: float,
        roll_axis: FloatArray,
    ) -> None:
        """Free-joint velocity from the rear contact's velocity (3,) and the Euler rates."""
        d = self.mjdata
        dr = self._parts.dof_root
        omega = psi_dot * np.array([0.0, 0.0, 1.0]) + phi_dot * roll_axis  # world [rad/s]
        d.qvel[dr : dr + 3] = v_contact + np.cross(omega, centre - contact)
        d.qvel[dr + 3 : dr + 6] = R.T @ omega  # the free joint's angular velocity is local

    def _no_slip_spin(self, body: int) -> float:
        """Hinge rate [rad/s] that makes the wheel's contact point still (least squares)."""
        m, d = self.mjmodel, self.mjdata
        axle = d.xmat[body].reshape(3, 3)[:, 1]
        # MuJoCo's soft contact acts half-way into the penetration (sink < 0).
        point = ground_contact(d.xpos[body], axle) + np.array([0.0, 0.0, 0.5 * self._sink])
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jacp, None, point, body)
        vel = jacp @ d.qvel  # with this wheel's spin still at zero
        w = np.cross(axle, point - d.xpos[body])  # contact velocity per unit spin
        return float(-np.dot(vel, w) / np.dot(w, w))

    def _set_ctrl(self, delta_dot: float) -> None:
        ctrl = self.mjdata.ctrl
        ctrl[self._parts.act_drive] = self._v_sp / self._r_roll  # rear wheel rate [rad/s]
        ctrl[self._parts.act_steer] = self._delta_sp  # steering angle [rad]
        ctrl[self._parts.act_rate] = delta_dot  # steering rate [rad/s]

    def _update_rolling_radius(self) -> None:
        """Rolling radius [m] of the rear tyre at the present lean, for the speed servo."""
        R = self.mjdata.xmat[self._parts.frame]  # row-major 3 x 3: R[2, 1], R[2, 2] at 7, 8
        phi = float(np.arctan2(R[7], R[8]))
        self._r_roll = rolling_radius(self._r, self._w, phi) + 0.5 * self._sink

    def advance(self, u: FloatArray, duration: float) -> None:
        """Hold u = (v_dot, delta_dot) (2,) for `duration` [s], integrating the set-points.

        The speed set-point becomes the rear wheel's rate set-point through the rolling radius
        at the lean of the start of the call (updated once per call).
        """
        m, d = self.mjmodel, self.mjdata
        uu = np.asarray(u, dtype=np.float64)
        v_dot, delta_dot = float(uu[0]), float(uu[1])
        steps = max(1, round(duration / self.timestep))
        dt = m.opt.timestep
        self._kinematics = None
        self._fresh = self._sat_fresh = False
        if self._kernels:
            self._v_sp, self._delta_sp, self._r_roll = _plant_kernels().advance(
                m._address, d._address, d.ctrl, d.xmat, self._parts.frame, self._r, self._w,
                self._sink, self._v_sp, self._delta_sp, v_dot, delta_dot, dt, steps, self._acts,
                d.actuator_force, self._bounds, self._sat,
            )  # fmt: skip
            self._sat_fresh = True
            self._check_contacts()
            return
        self._update_rolling_radius()
        # The set-points of every physics step at once: each step adds v_dot dt and
        # delta_dot dt to the last (an accumulate adds in order, as a loop would).
        sp, rows = self._buffers(steps)
        sp[0, 0], sp[1, 0] = self._v_sp, self._delta_sp
        sp[0, 1:], sp[1, 1:] = v_dot * dt, delta_dot * dt
        np.add.accumulate(sp, axis=1, out=sp)
        ctrl = d.ctrl
        rows[:] = ctrl
        parts = self._parts
        rows[:, parts.act_drive] = sp[0, 1:] / self._r_roll  # rear wheel rate [rad/s]
        rows[:, parts.act_steer] = sp[1, 1:]  # steering angle [rad]
        rows[:, parts.act_rate] = delta_dot  # steering rate [rad/s]
        for row in rows:
            ctrl[:] = row
            mujoco.mj_step(m, d)
        self._v_sp, self._delta_sp = float(sp[0, -1]), float(sp[1, -1])
        self._check_contacts()
        # mj_step leaves xpos / xmat at the start of its last step: bring them to qpos.
        mujoco.mj_kinematics(m, d)

    def _check_contacts(self) -> None:
        """Latch the first forbidden ground contact among those of the last physics step."""
        m, d = self.mjmodel, self.mjdata
        allowed = self._parts.allowed
        # Forbidden contacts are read once per call, from the contacts of its last physics
        # step. That misses nothing a run reports: a part other than a tyre reaches the
        # ground only in a fall, and a fall does not undo itself within one control period
        # (10 ms); on every shipped scenario the first control step with a forbidden contact
        # at any physics step and the first with one at its last step are the same (none
        # has one: the roll limit ends the runs that fall first; tests/test_plant_contacts.py).
        if self._touch is None and not allowed[d.contact.geom[: d.ncon]].all():
            pair = d.contact.geom[: d.ncon]
            g = int(pair[~allowed[pair]][0])
            self._touch = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"

    def _buffers(self, steps: int) -> tuple[FloatArray, FloatArray]:
        """Scratch arrays of `advance` for `steps` physics steps: set-points (2 x steps + 1)
        and actuator controls (steps x nu), kept between calls."""
        sp, rows = self._scratch
        if rows.shape[0] != steps:
            sp, rows = np.empty((2, steps + 1)), np.empty((steps, self.mjmodel.nu))
            self._scratch = (sp, rows)
        return sp, rows

    def _frame_kinematics(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rear contact (3,), the velocity (3,) of the frame point there, and R (3 x 3).

        Computed once per state of the simulation (state() and planar_velocity() both ask;
        reset() and advance() clear the cache)."""
        if self._kinematics is not None:
            return self._kinematics
        d = self.mjdata
        R = d.xmat[self._parts.frame].reshape(3, 3)
        centre = d.xpos[self._parts.frame]
        contact = ground_contact(
            d.xpos[self._parts.rear], d.xmat[self._parts.rear].reshape(3, 3)[:, 1]
        )
        dr = self._parts.dof_root
        wx, wy, wz = R @ d.qvel[dr + 3 : dr + 6]  # world angular velocity [rad/s]
        rx, ry, rz = contact - centre
        # v + omega x r, written out: np.cross costs ~50 us a call on 3-vectors.
        spin = np.array([wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx])
        self._kinematics = (contact, d.qvel[dr : dr + 3] + spin, R.copy())
        return self._kinematics

    def _state_kernel(self) -> None:
        """_x_buf, _vel_buf from the compiled twin of state() and planar_velocity()."""
        if not self._fresh:
            d, parts = self.mjdata, self._parts
            _plant_kernels().state(
                d.xpos, d.xmat, d.qvel, d.qpos, parts.frame, parts.rear, parts.dof_root,
                parts.qpos["steer"], self._x_buf, self._vel_buf,
            )  # fmt: skip
            self._fresh = True

    def state(self) -> FloatArray:
        """Paper state (7,): rear contact x, y, heading, roll, roll rate, speed, steering."""
        if self._kernels:
            self._state_kernel()
            return self._x_buf.copy()
        d = self.mjdata
        contact, vel, R = self._frame_kinematics()
        psi, theta, phi = yaw_pitch_roll(R)
        dr = self._parts.dof_root
        wx, wy, wz = d.qvel[dr + 3 : dr + 6]  # body-frame angular velocity [rad/s]
        phi_dot = wx + (wy * np.sin(phi) + wz * np.cos(phi)) * np.tan(theta)  # Z-Y-X rates
        v = vel[0] * np.cos(psi) + vel[1] * np.sin(psi)
        delta = d.qpos[self._parts.qpos["steer"]]
        return np.array([contact[0], contact[1], psi, phi, phi_dot, v, delta])

    def measured_input(self) -> FloatArray:
        """(v_dot [m/s^2], delta_dot [rad/s]): the rear wheel's angular acceleration times
        its rolling radius, and the steering hinge's rate."""
        d = self.mjdata
        v_dot = float(d.qacc[self._parts.dof["rear_wheel"]]) * self._r_roll
        return np.array([v_dot, float(d.qvel[self._parts.dof["steer"]])])

    def planar_velocity(self) -> FloatArray:
        """(x_dot, y_dot) [m/s] of the rear frame's point at the rear contact."""
        if self._kernels:
            self._state_kernel()
            return self._vel_buf.copy()
        return np.asarray(self._frame_kinematics()[1][:2].copy())

    def failure(self) -> PlantFailure | None:
        """None while the bike is up, else why not: NaN, a non-tyre ground contact (latched
        since reset), or |roll| > 1 rad."""
        d = self.mjdata
        unstable = instability(d)
        if unstable is not None:
            return unstable
        if self._touch is not None:
            return PlantFailure("fell", f"{self._touch} touched the ground")
        phi = roll(d.xmat[self._parts.frame].reshape(3, 3))
        if abs(phi) > ROLL_LIMIT_RAD:
            return PlantFailure("fell", f"roll {phi:+.2f} rad exceeds 1 rad")
        return None

    def at_limit(self) -> np.ndarray | None:
        """(v_dot, delta_dot): the drive servo, and either steering servo, at its force or
        control range at the end of the last advance."""
        sat = self._sat if self._sat_fresh else self._limits.saturated(self.mjdata)
        return np.array([sat[0], sat[1] or sat[2]])

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        """World positions (nbody-1 x 3) and wxyz quaternions (nbody-1 x 4), world left out."""
        d = self.mjdata
        return np.array(d.xpos[1:]), np.array(d.xquat[1:])


def _plant_kernels() -> Any:
    """harness/plants/compiled/motorcycle.py, imported at first use (it imports numba)."""
    global _KERNELS
    if _KERNELS is None:
        from unimoto.harness.plants.compiled import motorcycle

        _KERNELS = motorcycle
    return _KERNELS


_KERNELS: Any = None


def _kernels_enabled() -> bool:
    """Whether runs take the compiled path (harness/compiled.py)."""
    from unimoto.harness import compiled

    return compiled.enabled()
