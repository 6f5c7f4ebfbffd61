"""The MuJoCo motorcycle plant: assets/mjcf/motorcycle.xml as the true riderless motorcycle.

The plant reports the state of the paper's 7-state model (models/motorcycle.py):
x, y of the rear tyre's contact point, the heading psi of the rear frame, its roll phi
(positive leaning right: right-hand rotation about the forward axis) and roll rate, the
forward speed v of the rear contact, and the steering hinge angle delta (positive left).
It takes the model's inputs (u1 = v_dot, u2 = delta_dot) and integrates them into servo
set-points: a speed set-point for the rear wheel's velocity servo and a steering-angle
set-point for the steering position servo (plus u2 itself as the steering-rate set-point).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.harness.plants.geometry import body_names, visual_geoms
from unimoto.harness.plants.health import instability
from unimoto.harness.shipped import mjcf_path
from unimoto.models.base import FloatArray
from unimoto.models.motorcycle import MotorcycleParams, motorcycle_model

_TYRES = ("rear_tyre", "front_tyre")
_GROUND = "ground"
_SETTLE_STEPS = 300  # physics steps standing still to measure the tyres' static sink


# ----------------------------------------------------------------------------- geometry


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
    theta = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    phi = float(np.arctan2(R[2, 1], R[2, 2]))
    return psi, theta, phi


def ground_contact(centre: FloatArray, axle: FloatArray) -> FloatArray:
    """Contact point (3,) on the ground z = 0 of a thin wheel with centre (3,) and axle (3,).

    The point lies in the wheel's plane, straight "down" from the centre within that plane
    (the direction of -z with its component along the axle removed), where that line meets
    the ground. At a lean phi it sits about r sin(phi) sideways of the centre's projection.
    """
    a = axle / np.linalg.norm(axle)
    down = np.array([0.0, 0.0, -1.0]) + a[2] * a  # -e_z minus its component along a
    down /= np.linalg.norm(down)
    return np.asarray(centre + (centre[2] / -down[2]) * down)


def rolling_radius(r: float, half_width: float, phi: float) -> float:
    """Distance [m] from the axle to the lowest point of an ellipsoid tyre at lean phi.

    The lowest point of the ellipsoid (half-sizes r, w, r) leaned by phi is at distance
    r^2 cos(phi) / sqrt(r^2 cos^2(phi) + w^2 sin^2(phi)) from the axle line: the wheel rolls on
    a radius a little under r (0.05 % at 0.3 rad for w / r = 0.1).
    """
    c, s = np.cos(phi), np.sin(phi)
    return float(r * r * c / np.hypot(r * c, half_width * s))


def build_spec(
    xml_path: Path, *, timestep: float, trail: float, head_angle: float
) -> mujoco.MjSpec:
    """Load the MJCF and set the fork geometry: trail [m] and steering-axis tilt [rad].

    The file holds a vertical steering axis through the front axle. The steering axis is
    tilted backwards by head_angle and moved so that it meets the ground `trail` ahead of the
    front contact, which stays where it was (the wheelbase does not change).
    """
    spec = mujoco.MjSpec.from_file(str(xml_path))
    spec.option.timestep = timestep
    if trail == 0.0 and head_angle == 0.0:
        return spec
    fork, front = spec.body("fork"), spec.body("front_wheel")
    r = float(spec.geom("front_tyre").size[0])
    x_front = float(fork.pos[0] + front.pos[0])  # front axle ahead of the rear axle [m]
    lam, c = head_angle, trail
    # The axis meets axle height (the frame origin's z) at x_front + c - r tan(lam).
    fork.pos = [x_front + c - r * np.tan(lam), 0.0, float(fork.pos[2])]
    fork.quat = [np.cos(-lam / 2), 0.0, np.sin(-lam / 2), 0.0]  # about +y: top tilts back
    # The front axle's offset (r tan(lam) - c) ahead of that point, in the tilted fork frame.
    a = r * np.tan(lam) - c
    offset = np.array([a * np.cos(lam), 0.0, -a * np.sin(lam)])
    front.pos = offset
    for name, side in (("fork_left", 1.0), ("fork_right", -1.0)):
        g = spec.geom(name)
        g.pos = offset + np.array([0.0, side * abs(float(g.pos[1])), float(g.pos[2])])
    fork.ipos = offset + np.array([0.0, 0.0, float(fork.ipos[2])])
    return spec


PAYLOAD_SIDE = 0.3  # [m] the payload is a solid cube of this side


def add_payload(spec: mujoco.MjSpec, mass: float, pos: tuple[float, float, float]) -> None:
    """A body "payload" welded to the rear frame at `pos` (frame coordinates [m]: x forward
    from the rear axle, y left, z up from the axle): a solid cube of `mass` [kg] and side
    PAYLOAD_SIDE, whose geom may touch nothing but the ground (a failure, as for the frame)."""
    body = spec.body("rear_frame").add_body(name="payload", pos=list(pos))
    body.explicitinertial = True
    body.mass = mass
    body.ipos = [0.0, 0.0, 0.0]
    body.inertia = [mass * PAYLOAD_SIDE**2 / 6.0] * 3
    half = PAYLOAD_SIDE / 2.0
    body.add_geom(
        name="payload",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half, half, half],
        contype=2,
        conaffinity=0,
        rgba=[0.85, 0.55, 0.2, 1.0],
    )


# ----------------------------------------------------------------------------- the plant


class MujocoMotorcyclePlant:
    """The riderless motorcycle in MuJoCo, seen through the paper model's state (Plant).

    Attributes:
      params: nominal MotorcycleParams (p, b, h, g) measured on the compiled model at
        mass_scale 1: wheelbase, CoM distance ahead of the rear contact, CoM height.
      model: motorcycle_model(params), the paper model whose state this plant reports.
      gyro_kappa: the wheels' gyroscopic ratio kappa = I_s / (m h r_w) of the nominal model
        (`MotorcycleParams.kappa`, an opt-in model term; `params` keeps kappa = 0): each
        wheel's inertia about its spin axis over its tyre radius, summed, / (m h), m the total
        mass (with equal radii exactly I_s / (m h r_w)). Mass-scale invariant.
      crown_kappa: the tyres' crown ratio a / (h - a) (`MotorcycleParams.kappa` too, opt-in):
        a = w^2 / r is the lateral radius of curvature of the ellipsoid tyre (half-width w,
        radius r) where it touches the ground. A leaned tyre rolls on its crown, so its contact
        moves a sin(phi) towards the lean and the bike must lean more: the static balance about
        the contact, g (h - a) sin(phi) = sigma v^2 (a + (h - a) cos(phi)), is the point-mass
        balance with a factor 1 + a / ((h - a) cos(phi)) on the centripetal term, taken at
        cos(phi) = 1 here.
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
        spec = build_spec(
            Path(xml_path) if xml_path else mjcf_path("motorcycle.xml"),
            timestep=timestep,
            trail=trail,
            head_angle=head_angle,
        )
        if payload_kg > 0.0:
            add_payload(spec, payload_kg, payload_pos)
        self.mjmodel = spec.compile()
        self.mjdata = mujoco.MjData(self.mjmodel)
        m = self.mjmodel
        self.timestep = timestep
        self.mass_scale = mass_scale

        def oid(kind: mujoco.mjtObj, name: str) -> int:
            return int(mujoco.mj_name2id(m, kind, name))

        self._frame = oid(mujoco.mjtObj.mjOBJ_BODY, "rear_frame")
        self._rear = oid(mujoco.mjtObj.mjOBJ_BODY, "rear_wheel")
        self._front = oid(mujoco.mjtObj.mjOBJ_BODY, "front_wheel")
        root = oid(mujoco.mjtObj.mjOBJ_JOINT, "root")
        self._qpos_root = int(m.jnt_qposadr[root])
        self._dof_root = int(m.jnt_dofadr[root])
        self._qpos_j: dict[str, int] = {}
        self._dof_j: dict[str, int] = {}
        for name in ("rear_wheel", "steer", "front_wheel"):
            j = oid(mujoco.mjtObj.mjOBJ_JOINT, name)
            self._qpos_j[name] = int(m.jnt_qposadr[j])
            self._dof_j[name] = int(m.jnt_dofadr[j])
        self._act_drive = oid(mujoco.mjtObj.mjOBJ_ACTUATOR, "drive")
        self._act_steer = oid(mujoco.mjtObj.mjOBJ_ACTUATOR, "steer_pos")
        self._act_rate = oid(mujoco.mjtObj.mjOBJ_ACTUATOR, "steer_vel")
        rear_tyre = oid(mujoco.mjtObj.mjOBJ_GEOM, "rear_tyre")
        self._rear_tyre = rear_tyre
        self._front_tyre = oid(mujoco.mjtObj.mjOBJ_GEOM, "front_tyre")
        self._pitch0 = 0.0  # frame pitch set by the last reset [rad]
        self._r = float(m.geom_size[rear_tyre, 0])  # rear tyre radius [m]
        self._w = float(m.geom_size[rear_tyre, 1])  # rear tyre half-width [m]
        # Geoms allowed to touch: the tyres and the ground itself.
        self._allowed = np.zeros(m.ngeom, dtype=bool)
        for name in (*_TYRES, _GROUND):
            self._allowed[oid(mujoco.mjtObj.mjOBJ_GEOM, name)] = True

        self._sink = 0.0
        self._r_roll = self._r  # rear rolling radius [m], see _update_rolling_radius
        self._v_sp = 0.0  # rear contact speed set-point [m/s]
        self._delta_sp = 0.0  # steering angle set-point [rad]
        self._touch: str | None = None
        self._kinematics: tuple[FloatArray, FloatArray, FloatArray] | None = None
        # The nominal model is measured without the payload: its mass is zero until then.
        payload = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "payload"))
        if payload >= 0:
            load = (float(m.body_mass[payload]), m.body_inertia[payload].copy())
            m.body_mass[payload], m.body_inertia[payload] = 0.0, 0.0
            mujoco.mj_setConst(m, self.mjdata)
        self.params = MotorcycleParams()  # placeholder until measured (reset reads p)
        self.params = self._measure_params()
        self.model = motorcycle_model(self.params)
        self.gyro_kappa = self._measure_gyro_kappa()
        self.crown_kappa = self._measure_crown_kappa()
        if mass_scale != 1.0:
            # Uniform scaling keeps every CoM, hence b and h; setConst refreshes the derived
            # quantities (subtree masses, constraint weights).
            m.body_mass[1:] *= mass_scale
            m.body_inertia[1:] *= mass_scale
            mujoco.mj_setConst(m, self.mjdata)
        if payload >= 0:
            m.body_mass[payload], m.body_inertia[payload] = load
            mujoco.mj_setConst(m, self.mjdata)
        # The vehicle as built (payload and mass scale included): what the model does not know.
        self.true_params = self._measure_params()
        self._sink = self._measure_sink()
        self.body_names: tuple[str, ...] = body_names(m)
        self.geoms: list[GeomVisual] = visual_geoms(m)
        self.reset(np.zeros(7), np.zeros(2))

    # -- construction helpers

    def _measure_params(self) -> MotorcycleParams:
        """p, b, h, g of the nominal model standing upright and straight (no sink)."""
        m, d = self.mjmodel, self.mjdata
        self.reset(np.zeros(7), np.zeros(2))
        rear = ground_contact(d.xpos[self._rear], d.xmat[self._rear].reshape(3, 3)[:, 1])
        front = ground_contact(d.xpos[self._front], d.xmat[self._front].reshape(3, 3)[:, 1])
        com = d.subtree_com[self._frame]
        fwd = d.xmat[self._frame].reshape(3, 3)[:, 0]
        return MotorcycleParams(
            p=float(np.linalg.norm((front - rear)[:2])),
            b=float(np.dot(com - rear, fwd)),
            h=float(com[2]),
            g=float(-m.opt.gravity[2]),
        )

    def _measure_gyro_kappa(self) -> float:
        """sum_w I_w / r_w / (m h) [-]: I_w the wheel's inertia about its hinge (spin) axis."""
        m = self.mjmodel
        ratio = 0.0
        for body, tyre in ((self._rear, self._rear_tyre), (self._front, self._front_tyre)):
            jnt = int(m.body_jntadr[body])
            R9 = np.zeros(9)
            mujoco.mju_quat2Mat(R9, m.body_iquat[body])
            R = R9.reshape(3, 3)  # inertial frame -> body frame
            axis = R.T @ m.jnt_axis[jnt]  # spin axis in the principal-axes frame
            spin = float(axis @ (m.body_inertia[body] * axis)) / float(axis @ axis)
            ratio += spin / float(m.geom_size[tyre, 0])
        mass = float(np.sum(m.body_mass))
        return ratio / (mass * self.params.h)

    def _measure_crown_kappa(self) -> float:
        """a / (h - a) [-], a = w^2 / r the tyres' mean crown radius at the contact [m]."""
        size = self.mjmodel.geom_size
        tyres = (self._rear_tyre, self._front_tyre)
        a = float(np.mean([size[g, 1] ** 2 / size[g, 0] for g in tyres]))
        return a / (self.params.h - a)

    def _measure_sink(self) -> float:
        """Static vertical offset [m] of the frame when it stands still on its tyres."""
        self.reset(np.zeros(7), np.zeros(2))
        z0 = float(self.mjdata.qpos[self._qpos_root + 2])
        for _ in range(_SETTLE_STEPS):
            mujoco.mj_step(self.mjmodel, self.mjdata)
        return float(self.mjdata.qpos[self._qpos_root + 2]) - z0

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
        d.qpos[self._qpos_j["steer"]] = delta
        contact = np.array([x, y, 0.0])
        theta = self._solve_pitch(contact, psi, phi)  # leaves the bike placed at theta
        mujoco.mj_comPos(m, d)  # for the Jacobians below
        R = d.xmat[self._frame].reshape(3, 3).copy()
        centre = d.xpos[self._frame].copy()
        # Z-Y-X Euler rates -> world angular velocity, with theta_dot = 0 [rad/s].
        heading = np.array([np.cos(psi), np.sin(psi), 0.0])
        roll_axis = R[:, 0]  # Rz(psi) Ry(theta) e_x
        axle = R[:, 1]
        rolling = np.array([axle[1], -axle[0], 0.0])  # rear tyre's rolling direction
        rolling *= 1.0 / np.dot(rolling, heading)  # scaled so that its heading part is 1
        d.qvel[self._dof_j["steer"]] = delta_dot
        self._set_frame_velocity(centre, contact, R, v * rolling, 0.0, phi_dot, roll_axis)
        # Yaw rate: the front contact's side velocity is affine in psi_dot; solve it to zero.
        front = self._front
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
        for body, joint in ((self._rear, "rear_wheel"), (self._front, "front_wheel")):
            d.qvel[self._dof_j[joint]] = self._no_slip_spin(body)
        self._v_sp = v
        self._delta_sp = delta
        self._update_rolling_radius()
        self._set_ctrl(delta_dot)
        self._touch = None
        self._pitch0 = theta
        mujoco.mj_forward(m, d)
        self._kinematics = None

    def _tyre_bottom(self, geom: int) -> float:
        """Height [m] of the lowest point of an ellipsoid tyre (after mj_kinematics)."""
        d = self.mjdata
        Rg = d.geom_xmat[geom].reshape(3, 3)
        return float(d.geom_xpos[geom, 2] - np.linalg.norm(self.mjmodel.geom_size[geom] * Rg[2]))

    def _place(self, contact: FloatArray, psi: float, theta: float, phi: float) -> None:
        """Frame at R = Rz(psi) Ry(theta) Rx(phi), rear tyre sunk by `sink` with its (thin-disc)
        contact at `contact`; runs mj_kinematics."""
        m, d = self.mjmodel, self.mjdata
        R3 = euler_zyx_matrix(psi, theta, phi)
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, R3.reshape(-1))
        axle = R3[:, 1]
        down = np.array([0.0, 0.0, -1.0]) + axle[2] * axle
        down /= np.linalg.norm(down)
        # The rear wheel geom shares the frame's orientation up to a spin about the axle,
        # under which the ellipsoid (r, w, r) is symmetric.
        half = np.linalg.norm(m.geom_size[self._rear_tyre] * R3[2])
        height = half + self._sink  # rear centre height [m]
        qr = self._qpos_root
        d.qpos[qr : qr + 3] = contact + (height / down[2]) * down  # down[2] < 0
        d.qpos[qr + 3 : qr + 7] = q
        mujoco.mj_kinematics(m, d)

    def _solve_pitch(self, contact: FloatArray, psi: float, phi: float) -> float:
        """Pitch [rad] that puts the front tyre's bottom level with the rear's (secant)."""

        def gap(theta: float) -> float:
            self._place(contact, psi, theta, phi)
            return self._tyre_bottom(self._front_tyre) - self._tyre_bottom(self._rear_tyre)

        t0, g0 = 0.0, gap(0.0)
        if abs(g0) < 1e-12:
            return 0.0
        t1 = 1e-3
        g1 = gap(t1)
        for _ in range(8):
            if g1 == g0 or abs(g1) < 1e-12:
                break
            t0, t1, g0 = t1, t1 - g1 * (t1 - t0) / (g1 - g0), g1
            g1 = gap(t1)
        if abs(g1) > 1e-9:
            raise RuntimeError(f"front tyre cannot rest on the ground (gap {g1:.2e} m)")
        return t1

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
        dr = self._dof_root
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
        ctrl[self._act_drive] = self._v_sp / self._r_roll  # rear wheel rate [rad/s]
        ctrl[self._act_steer] = self._delta_sp  # steering angle [rad]
        ctrl[self._act_rate] = delta_dot  # steering rate [rad/s]

    def _update_rolling_radius(self) -> None:
        """Rolling radius [m] of the rear tyre at the present lean, for the speed servo."""
        R = self.mjdata.xmat[self._frame]  # row-major 3 x 3: R[2, 1], R[2, 2] at 7, 8
        phi = float(np.arctan2(R[7], R[8]))
        self._r_roll = rolling_radius(self._r, self._w, phi) + 0.5 * self._sink

    def advance(self, u: FloatArray, duration: float) -> None:
        """Hold u = (v_dot, delta_dot) (2,) for `duration` [s], integrating the set-points.

        The speed set-point becomes the rear wheel's rate set-point through the rolling radius
        at the lean of the start of the call (updated once per call).
        """
        m, d = self.mjmodel, self.mjdata
        self._update_rolling_radius()
        v_dot, delta_dot = (float(s) for s in np.asarray(u, dtype=np.float64))
        steps = max(1, round(duration / self.timestep))
        dt = m.opt.timestep
        allowed = self._allowed
        for _ in range(steps):
            self._v_sp += v_dot * dt
            self._delta_sp += delta_dot * dt
            self._set_ctrl(delta_dot)
            mujoco.mj_step(m, d)
            if self._touch is None and not allowed[d.contact.geom[: d.ncon]].all():
                pair = d.contact.geom[: d.ncon]
                g = int(pair[~allowed[pair]][0])
                self._touch = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        # mj_step leaves xpos / xmat at the start of its last step: bring them to qpos.
        mujoco.mj_kinematics(m, d)
        self._kinematics = None

    def _frame_kinematics(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Rear contact (3,), the velocity (3,) of the frame point there, and R (3 x 3).

        Computed once per state of the simulation (state() and planar_velocity() both ask;
        reset() and advance() clear the cache)."""
        if self._kinematics is not None:
            return self._kinematics
        d = self.mjdata
        R = d.xmat[self._frame].reshape(3, 3)
        centre = d.xpos[self._frame]
        contact = ground_contact(d.xpos[self._rear], d.xmat[self._rear].reshape(3, 3)[:, 1])
        dr = self._dof_root
        wx, wy, wz = R @ d.qvel[dr + 3 : dr + 6]  # world angular velocity [rad/s]
        rx, ry, rz = contact - centre
        # v + omega x r, written out: np.cross costs ~50 us a call on 3-vectors.
        spin = np.array([wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx])
        self._kinematics = (contact, d.qvel[dr : dr + 3] + spin, R.copy())
        return self._kinematics

    def state(self) -> FloatArray:
        """Paper state (7,): rear contact x, y, heading, roll, roll rate, speed, steering."""
        d = self.mjdata
        contact, vel, R = self._frame_kinematics()
        psi, theta, phi = yaw_pitch_roll(R)
        dr = self._dof_root
        wx, wy, wz = d.qvel[dr + 3 : dr + 6]  # body-frame angular velocity [rad/s]
        phi_dot = wx + (wy * np.sin(phi) + wz * np.cos(phi)) * np.tan(theta)  # Z-Y-X rates
        v = vel[0] * np.cos(psi) + vel[1] * np.sin(psi)
        delta = d.qpos[self._qpos_j["steer"]]
        return np.array([contact[0], contact[1], psi, phi, phi_dot, v, delta])

    def measured_input(self) -> FloatArray:
        """(v_dot [m/s^2], delta_dot [rad/s]): the rear wheel's angular acceleration times
        its rolling radius, and the steering hinge's rate."""
        d = self.mjdata
        v_dot = float(d.qacc[self._dof_j["rear_wheel"]]) * self._r_roll
        return np.array([v_dot, float(d.qvel[self._dof_j["steer"]])])

    def planar_velocity(self) -> FloatArray:
        """(x_dot, y_dot) [m/s] of the rear frame's point at the rear contact."""
        return np.asarray(self._frame_kinematics()[1][:2].copy())

    def failure(self) -> str | None:
        """None while the bike is up, else why not: NaN, a non-tyre ground contact (latched
        since reset), or |roll| > 1 rad."""
        d = self.mjdata
        unstable = instability(d)
        if unstable is not None:
            return unstable
        if self._touch is not None:
            return f"{self._touch} touched the ground"
        phi = yaw_pitch_roll(d.xmat[self._frame].reshape(3, 3))[2]
        if abs(phi) > 1.0:
            return f"roll {phi:+.2f} rad exceeds 1 rad"
        return None

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        """World positions (nbody-1 x 3) and wxyz quaternions (nbody-1 x 4), world left out."""
        d = self.mjdata
        return np.array(d.xpos[1:]), np.array(d.xquat[1:])
