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

from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.harness.plants import failures as fc
from unimoto.harness.plants.base import ROLL_LIMIT_RAD, PlantFailure
from unimoto.harness.plants.contacts import contact_views
from unimoto.harness.plants.forces import no_forces
from unimoto.harness.plants.geometry import body_names, visual_geoms
from unimoto.harness.plants.health import UNSTABLE_INDICES, route_warnings
from unimoto.harness.plants.limits import ActuatorLimits
from unimoto.harness.plants.motorcycle.frame import ground_contact, rolling_radius
from unimoto.harness.plants.motorcycle.identify import (
    Identity,
    identify,
    measure_params,
    static_sink,
)
from unimoto.harness.plants.motorcycle.pose import solve_pitch
from unimoto.harness.plants.motorcycle.spec import Parts, add_payload, build_spec
from unimoto.harness.plants.motorcycle.step import (
    MotorcycleRecord,
    motorcycle_advance,
    motorcycle_failure,
    motorcycle_measured_input,
    motorcycle_poses,
    motorcycle_state,
)
from unimoto.harness.plants.road import RoadGeom, add_road, ice_record, switched_off
from unimoto.harness.shipped import mjcf_path
from unimoto.models.base import FloatArray
from unimoto.models.kernel import Backend, entry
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
    road: Sequence[RoadGeom] = (),
) -> tuple[mujoco.MjModel, Identity]:
    """The compiled vehicle as built (masses scaled, payload on, the road's geoms added) and
    the Identity of its nominal build (mass scale 1, no payload, the road's collisions off:
    what the controller's model may know)."""
    spec = build_spec(
        Path(xml_path) if xml_path else mjcf_path("motorcycle.xml"),
        timestep=timestep,
        trail=trail,
        head_angle=head_angle,
    )
    if payload_kg > 0.0:
        add_payload(spec, payload_kg, payload_pos)
    add_road(spec, road)
    m = spec.compile()
    scratch = mujoco.MjData(m)
    # The nominal model is measured without the payload: its mass is zero until then.
    payload = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "payload"))
    if payload >= 0:
        load = (float(m.body_mass[payload]), m.body_inertia[payload].copy())
        m.body_mass[payload], m.body_inertia[payload] = 0.0, 0.0
        mujoco.mj_setConst(m, scratch)
    with switched_off(m):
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
        road: Sequence[RoadGeom] = (),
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
            road=road,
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
        with switched_off(m):  # measured at the origin, whatever the road there
            self.true_params = measure_params(m, parts)
            self._sink = static_sink(m, parts)
        self._r = float(m.geom_size[parts.rear_tyre, 0])  # rear tyre radius [m]
        self._w = float(m.geom_size[parts.rear_tyre, 1])  # rear tyre half-width [m]
        self._pitch0 = 0.0  # frame pitch set by the last reset [rad]
        lim = self._limits
        d = self.mjdata
        self.backend: Backend = "compiled"
        self.record = MotorcycleRecord(
            m_addr=m._address,
            d_addr=d._address,
            qpos=d.qpos,
            qvel=d.qvel,
            qacc=d.qacc,
            xpos=d.xpos,
            xmat=d.xmat,
            xquat=d.xquat,
            ctrl=d.ctrl,
            force=d.actuator_force,
            warning=d.warning.number,
            ncon=np.zeros(1, dtype=np.int32),  # the views of d's, after the reset below
            contact_geom=np.zeros((0, 2), dtype=np.int32),
            unstable=np.array(UNSTABLE_INDICES, dtype=np.int64),
            allowed=np.asarray(parts.allowed, dtype=np.bool_),
            frame=parts.frame,
            rear=parts.rear,
            dof_root=parts.dof_root,
            steer_qpos=parts.qpos["steer"],
            rear_dof=parts.dof["rear_wheel"],
            steer_dof=parts.dof["steer"],
            act=np.array([parts.act_drive, parts.act_steer, parts.act_rate], dtype=np.int64),
            radius=self._r,
            half_width=self._w,
            sink=self._sink,
            dt=float(m.opt.timestep),
            timestep=timestep,
            roll_limit=ROLL_LIMIT_RAD,
            bounds=np.array([lim.force_lo, lim.force_hi, lim.ctrl_lo, lim.ctrl_hi]),
            sp=np.array([0.0, 0.0, self._r]),
            saturated=np.zeros(3, dtype=np.bool_),
            forces=no_forces(d.xfrc_applied),
            ice=ice_record(m, d, road, ("rear_tyre", "front_tyre")),
        )
        self.body_names: tuple[str, ...] = body_names(m)
        self.geoms: list[GeomVisual] = visual_geoms(m)
        self.reset(np.zeros(7), np.zeros(2))  # tyres on the ground: contacts to locate
        ncon, geom = contact_views(m, d)
        self.record = self.record._replace(ncon=ncon, contact_geom=geom)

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
        sp = self.record.sp
        sp[0], sp[1] = v, delta
        R = d.xmat[self._parts.frame]  # row-major 3 x 3: R[2, 1], R[2, 2] at 7, 8
        phi_now = float(np.arctan2(R[7], R[8]))
        sp[2] = rolling_radius(self._r, self._w, phi_now) + 0.5 * self._sink
        self._set_ctrl(delta_dot)
        self._pitch0 = theta
        mujoco.mj_forward(m, d)
        self.record.saturated[:] = self._limits.saturated(d)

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
        ctrl, sp = self.mjdata.ctrl, self.record.sp
        ctrl[self._parts.act_drive] = sp[0] / sp[2]  # rear wheel rate [rad/s]
        ctrl[self._parts.act_steer] = sp[1]  # steering angle [rad]
        ctrl[self._parts.act_rate] = delta_dot  # steering rate [rad/s]

    def advance(self, u: FloatArray, duration: float) -> None:
        """Hold u = (v_dot, delta_dot) (2,) for `duration` [s], integrating the set-points
        (`step.motorcycle_advance`)."""
        ADVANCE.run(self.backend)(self.record, np.asarray(u, dtype=np.float64), float(duration))

    def state(self) -> FloatArray:
        """Paper state (7,): rear contact x, y, heading, roll, roll rate, speed, steering."""
        x, vel = np.empty(7), np.empty(2)
        STATE.run(self.backend)(self.record, x, vel)
        return x

    def measured_input(self) -> FloatArray:
        """(v_dot [m/s^2], delta_dot [rad/s]): the rear wheel's angular acceleration times
        its rolling radius, and the steering hinge's rate."""
        out = np.empty(2)
        MEASURED_INPUT.run(self.backend)(self.record, out)
        return out

    def planar_velocity(self) -> FloatArray:
        """(x_dot, y_dot) [m/s] of the rear frame's point at the rear contact."""
        x, vel = np.empty(7), np.empty(2)
        STATE.run(self.backend)(self.record, x, vel)
        return vel

    def failure(self) -> PlantFailure | None:
        """None while the bike is up, else why not: NaN, a non-tyre ground contact, or
        |roll| > 1 rad."""
        code, figure = FAILURE.run(self.backend)(self.record)
        return self.describe_failure(int(code), float(figure))

    def describe_failure(self, code: int, figure: float) -> PlantFailure | None:
        """The PlantFailure of a failure code and figure of `step.motorcycle_failure`."""
        name = ""
        if code == fc.TOUCHED:
            g = int(figure)
            name = mujoco.mj_id2name(self.mjmodel, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        return fc.plant_failure(code, figure, geom_name=name)

    def at_limit(self) -> np.ndarray | None:
        """(v_dot, delta_dot): the drive servo, and either steering servo, at its force or
        control range at the end of the last advance."""
        sat = self.record.saturated
        return np.array([sat[0], sat[1] or sat[2]])

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        """World positions (nbody-1 x 3) and wxyz quaternions (nbody-1 x 4), world left out."""
        nb = len(self.body_names)
        pos, quat = np.empty((nb, 3)), np.empty((nb, 4))
        POSES.run(self.backend)(self.record, pos, quat)
        return pos, quat


ADVANCE = entry(motorcycle_advance)
STATE = entry(motorcycle_state)
FAILURE = entry(motorcycle_failure)
POSES = entry(motorcycle_poses)
MEASURED_INPUT = entry(motorcycle_measured_input)
