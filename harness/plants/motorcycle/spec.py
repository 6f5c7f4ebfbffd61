"""The motorcycle's MJCF as a MuJoCo spec: fork geometry (trail, steering-axis tilt), an
optional payload, and the indices of the parts the plant reads and drives."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from unimoto.harness.plants.road import road_ids

TYRES = ("rear_tyre", "front_tyre")
GROUND = "ground"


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


@dataclass(frozen=True)
class Parts:
    """Indices into a compiled motorcycle model of what the plant reads and drives.

    frame / rear / front: bodies (rear frame, rear wheel, front wheel); qpos_root / dof_root:
    the free joint's addresses; qpos / dof: the hinges' (rear_wheel, steer, front_wheel);
    act_drive / act_steer / act_rate: the rear wheel's rate servo and the steering position
    and rate servos; rear_tyre / front_tyre: geoms; allowed: (ngeom,) the geoms that may
    touch (the tyres, the ground itself and the road's geoms).
    """

    frame: int
    rear: int
    front: int
    qpos_root: int
    dof_root: int
    qpos: dict[str, int]
    dof: dict[str, int]
    act_drive: int
    act_steer: int
    act_rate: int
    rear_tyre: int
    front_tyre: int
    allowed: np.ndarray

    @staticmethod
    def of(m: mujoco.MjModel) -> Parts:
        def oid(kind: mujoco.mjtObj, name: str) -> int:
            return int(mujoco.mj_name2id(m, kind, name))

        body, joint, act, geom = (
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_JOINT,
            mujoco.mjtObj.mjOBJ_ACTUATOR,
            mujoco.mjtObj.mjOBJ_GEOM,
        )
        root = oid(joint, "root")
        hinges = {name: oid(joint, name) for name in ("rear_wheel", "steer", "front_wheel")}
        allowed = np.zeros(m.ngeom, dtype=bool)
        for name in (*TYRES, GROUND):
            allowed[oid(geom, name)] = True
        allowed[road_ids(m)] = True  # the road is ground
        return Parts(
            frame=oid(body, "rear_frame"),
            rear=oid(body, "rear_wheel"),
            front=oid(body, "front_wheel"),
            qpos_root=int(m.jnt_qposadr[root]),
            dof_root=int(m.jnt_dofadr[root]),
            qpos={n: int(m.jnt_qposadr[j]) for n, j in hinges.items()},
            dof={n: int(m.jnt_dofadr[j]) for n, j in hinges.items()},
            act_drive=oid(act, "drive"),
            act_steer=oid(act, "steer_pos"),
            act_rate=oid(act, "steer_vel"),
            rear_tyre=oid(geom, "rear_tyre"),
            front_tyre=oid(geom, "front_tyre"),
            allowed=allowed,
        )
