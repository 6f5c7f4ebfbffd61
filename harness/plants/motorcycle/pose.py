"""Placing the motorcycle on the ground: the frame at a heading, pitch and roll, its rear tyre
sunk by the static sink with its contact at a given point, the pitch solved so that the front
tyre rests on the ground as the rear one does."""

from __future__ import annotations

import mujoco
import numpy as np

from unimoto.harness.plants.motorcycle.frame import euler_zyx_matrix
from unimoto.harness.plants.motorcycle.spec import Parts
from unimoto.models.base import FloatArray


def tyre_bottom(m: mujoco.MjModel, d: mujoco.MjData, geom: int) -> float:
    """Height [m] of the lowest point of an ellipsoid tyre (after mj_kinematics)."""
    Rg = d.geom_xmat[geom].reshape(3, 3)
    return float(d.geom_xpos[geom, 2] - np.linalg.norm(m.geom_size[geom] * Rg[2]))


def place(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    parts: Parts,
    contact: FloatArray,
    psi: float,
    theta: float,
    phi: float,
    *,
    sink: float,
) -> None:
    """Frame at R = Rz(psi) Ry(theta) Rx(phi), rear tyre sunk by `sink` [m] with its
    (thin-disc) contact at `contact` (3,); runs mj_kinematics."""
    R3 = euler_zyx_matrix(psi, theta, phi)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, R3.reshape(-1))
    axle = R3[:, 1]
    down = np.array([0.0, 0.0, -1.0]) + axle[2] * axle
    down /= np.linalg.norm(down)
    # The rear wheel geom shares the frame's orientation up to a spin about the axle,
    # under which the ellipsoid (r, w, r) is symmetric.
    half = np.linalg.norm(m.geom_size[parts.rear_tyre] * R3[2])
    height = half + sink  # rear centre height [m]
    qr = parts.qpos_root
    d.qpos[qr : qr + 3] = contact + (height / down[2]) * down  # down[2] < 0
    d.qpos[qr + 3 : qr + 7] = q
    mujoco.mj_kinematics(m, d)


def solve_pitch(
    m: mujoco.MjModel,
    d: mujoco.MjData,
    parts: Parts,
    contact: FloatArray,
    psi: float,
    phi: float,
    *,
    sink: float,
) -> float:
    """Pitch [rad] that puts the front tyre's bottom level with the rear's (secant); leaves
    the bike placed at it."""

    def gap(theta: float) -> float:
        place(m, d, parts, contact, psi, theta, phi, sink=sink)
        return tyre_bottom(m, d, parts.front_tyre) - tyre_bottom(m, d, parts.rear_tyre)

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


def stand_upright(m: mujoco.MjModel, d: mujoco.MjData, parts: Parts, *, sink: float) -> None:
    """Reset `d` to the bike standing still, upright and straight at the origin (mj_forward)."""
    mujoco.mj_resetData(m, d)
    d.qpos[parts.qpos["steer"]] = 0.0
    solve_pitch(m, d, parts, np.zeros(3), 0.0, 0.0, sink=sink)
    mujoco.mj_forward(m, d)
