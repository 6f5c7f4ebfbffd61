"""A whole control step of the fused loop on the MuJoCo unicycle plant, in one kernel.

`control_step` does, for the differential-drive robot (harness/plants/unicycle.py), what
harness/fused.py does in Python between two kernel calls: sample the plant (`state`,
`planar_velocity`, `body_poses`), check it as `failure()` does (a non-finite state,
MuJoCo's instability warnings, the chassis tilt), write the step's samples, decide (the
fused kernel), advance the plant (`advance`: the rate-limited wheel-speed commands, mj_step
by address, the heading unwrapped as the Python plant unwraps it), read its limits, and
predict with the filter. The arithmetic follows the Python line by line (numpy's arctan2
through models/compiled/npmath.py), so the rows are the stage loop's bit for bit
(tests/test_plant_kernels.py, tests/test_compiled_path.py).

The unicycle has no forbidden contacts: its `failure()` reads no contact list. A step
that the Python loop would refuse, or might (an input that is not finite, a tilt within
1e-12 rad of the limit, where the two arccos could differ in the last bit), is REFUSED,
and the stage loop runs the scenario with the Python plant.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from unimoto.harness.plants.compiled.mjcalls import mj_kinematics, mj_step
from unimoto.harness.plants.compiled.steps import (
    A_U,
    DECIDED,
    REFUSED,
    SAMPLED,
    decide,
    now,
    predict,
    sampled,
)
from unimoto.models.base import FloatArray
from unimoto.models.compiled.jit import njit
from unimoto.models.primitives import arctan2

__all__ = ["DECIDED", "REFUSED", "SAMPLED", "control_step", "keep", "view_args"]

CHECKS_CONTACTS = False
# The tilt margin below which a step is refused (see the module's text) [rad].
_TILT_MARGIN = 1e-12


@njit
def wrap(a: float) -> float:
    """`models.base.wrap_angle` of one angle: (a + pi) mod 2 pi - pi, in [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit
def unwrap(qpos: FloatArray, i0: int, theta: float) -> float:
    """`MujocoUnicyclePlant._unwrap_heading`: the heading nearest theta [rad] of the free
    joint's quaternion at qpos[i0 + 3 : i0 + 7] (wxyz; `yaw_of_quat`)."""
    w, x, y, z = qpos[i0 + 3], qpos[i0 + 4], qpos[i0 + 5], qpos[i0 + 6]
    yaw = arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
    return theta + wrap(yaw - theta)


@njit
def advance(
    m_addr: int,
    d_addr: int,
    qpos: FloatArray,
    ctrl: FloatArray,
    force: FloatArray,
    i0: int,
    act: np.ndarray,
    bounds: FloatArray,
    cmd: FloatArray,
    target0: float,
    target1: float,
    max_step: float,
    steps: int,
    unwrap_steps: int,
    theta: float,
) -> tuple[float, bool]:
    """`MujocoUnicyclePlant.advance` towards the wheel speeds (target0, target1) [rad/s]:
    `steps` physics steps, the commands cmd (2,) rate-limited by max_step a step (in place),
    the heading unwrapped after each stretch. Returns the unwrapped heading and whether a
    wheel is limited at the end (still rate-limited, or at its force or control range;
    bounds (4 x 2): force_lo, force_hi, ctrl_lo, ctrl_hi)."""
    done = 0
    while done < steps:
        if cmd[0] != target0 or cmd[1] != target1:
            for i, target in ((0, target0), (1, target1)):
                diff = target - cmd[i]
                cmd[i] = target if abs(diff) <= max_step else cmd[i] + np.sign(diff) * max_step
            ctrl[act[0]] = cmd[0]
            ctrl[act[1]] = cmd[1]
            mj_step(m_addr, d_addr)
            done += 1
        else:
            chunk = min(steps - done, unwrap_steps)
            for _ in range(chunk):
                mj_step(m_addr, d_addr)
            done += chunk
        theta = unwrap(qpos, i0, theta)
    limited = cmd[0] != target0 or cmd[1] != target1
    for i in range(2):
        f, c = force[act[i]], ctrl[act[i]]
        if f <= bounds[0, i] or f >= bounds[1, i] or c <= bounds[2, i] or c >= bounds[3, i]:
            limited = True
    return theta, limited


@njit
def control_step(
    k: int,
    last: bool,
    contacts: bool,
    geoms: np.ndarray,
    plant: Any,
    run: Any,
    sens: Any,
    filt: Any,
    ctl: Any,
    pred: Any,
    spent: FloatArray,
    ts: np.ndarray,
) -> int:
    """Control step k (see the module's text); contacts and geoms are not read (the
    motorcycle's step takes them). spent (3,): seconds added to the controller, plant and
    estimator stages."""
    (m_addr, d_addr, qpos, qvel, xpos, xquat, ctrl, force, warn, unstable, ints, floats, cmd,
     heading, acts, bounds, limited_now) = plant  # fmt: skip
    i0, j0, steps, clk, unwrap_steps = ints[0], ints[1], ints[2], ints[3], ints[4]
    radius, track, max_step, max_tilt, bound = (
        floats[0], floats[1], floats[2], floats[3], floats[4],
    )  # fmt: skip
    a_x, a_vel, body_pos, body_quat, at_limit = run[1], run[2], run[3], run[4], run[5]
    u_noise, noisy = run[9], run[10]
    # sample: state, planar velocity, body poses (after mj_kinematics), then `failure()`
    a_x[k, 0], a_x[k, 1], a_x[k, 2] = qpos[i0], qpos[i0 + 1], heading[0]
    a_vel[k, 0], a_vel[k, 1] = qvel[j0], qvel[j0 + 1]
    mj_kinematics(m_addr, d_addr)  # mj_step leaves xpos / xquat at its last step's start
    body_pos[k] = xpos[1:]
    body_quat[k] = xquat[1:]
    for a in (qpos, qvel):
        for i in range(len(a)):
            if not np.isfinite(a[i]):
                return REFUSED
    for i in unstable:
        if warn[i] > 0:
            return REFUSED
    qx, qy = qpos[i0 + 4], qpos[i0 + 5]
    up = 1.0 - 2.0 * (qx * qx + qy * qy)  # world z of the chassis z axis
    if math.acos(min(max(up, -1.0), 1.0)) > max_tilt - _TILT_MARGIN:
        return REFUSED
    xk = a_x[k]
    if last:
        return sampled(xk, run[6][k], bound)
    # estimate and control
    if decide(k, xk, run, sens, filt, ctl, bound, spent, clk, ts) != DECIDED:
        return REFUSED
    c1 = now(clk, ts)
    # advance (`wheel_speeds` of the applied input), then the limits at the period's end
    u = ctl[A_U][k]
    v, w = u[0], u[1]
    if noisy:
        v, w = v + u_noise[k, 0], w + u_noise[k, 1]
    if not (np.isfinite(v) and np.isfinite(w)):
        return REFUSED
    half = 0.5 * track * w
    heading[0], limited = advance(
        m_addr, d_addr, qpos, ctrl, force, i0, acts, bounds, cmd, (v - half) / radius,
        (v + half) / radius, max_step, steps, unwrap_steps, heading[0],
    )  # fmt: skip
    limited_now[0] = limited
    at_limit[k, 0] = limited
    at_limit[k, 1] = limited
    c2 = now(clk, ts)
    spent[1] += c2 - c1
    predict(pred, filt, ctl, u)
    spent[2] += now(clk, ts) - c2
    return DECIDED


def view_args(plant: Any, steps: int) -> tuple[Any, ...]:
    """The plant tuple of `control_step` for a reset MuJoCo unicycle plant taking `steps`
    physics steps a control period (views of its MjData, its indices and constants, its
    commands and heading, which the kernel updates in place)."""
    import time

    from unimoto.harness.loop import DIVERGED_POSITION_M
    from unimoto.harness.plants import unicycle as uni
    from unimoto.harness.plants.health import UNSTABLE_INDICES

    m, d, lim = plant.mj_model, plant.mj_data, plant._limits
    ints = np.array(
        [plant._qpos0, plant._qvel0, steps, time.CLOCK_MONOTONIC, uni._UNWRAP_STEPS],
        dtype=np.int64,
    )
    floats = np.array(
        [plant.wheel_radius, plant.track, plant.wheel_accel_limit * plant.timestep,
         uni._MAX_TILT, DIVERGED_POSITION_M]
    )  # fmt: skip
    return (
        m._address, d._address, d.qpos, d.qvel, d.xpos, d.xquat, d.ctrl, d.actuator_force,
        d.warning.number, np.array(UNSTABLE_INDICES, dtype=np.int64), ints, floats,
        np.array(plant._cmd, dtype=np.float64), np.array([plant._theta]),
        np.asarray(plant._act, dtype=np.int64),
        np.array([lim.force_lo, lim.force_hi, lim.ctrl_lo, lim.ctrl_hi], dtype=np.float64),
        np.array([plant._limited], dtype=np.bool_),
    )  # fmt: skip


def keep(plant: Any, view: tuple[Any, ...]) -> None:
    """Hand the plant what the kernel changed outside MjData: its wheel-speed commands,
    its unwrapped heading and whether a wheel was limited at the last advance."""
    plant._cmd = view[12].copy()
    plant._theta = float(view[13][0])
    plant._limited = bool(view[16][0])
