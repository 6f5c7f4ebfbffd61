"""A whole control step of the fused loop on the compiled motorcycle plant, in one kernel.

`control_step` is, for the MuJoCo motorcycle, what harness/fused.py does in Python between
two kernel calls: sample the plant (its state kernel), check it as `failure()` does (a
forbidden ground contact of the last physics step, MuJoCo's instability warnings, a
non-finite state, the roll limit), write the step's samples, decide (the fused kernel,
controllers/compiled/fused.py), advance the plant (its advance kernel, mj_step by
address), read its actuator limits, and predict with the filter. The order and the numbers
are the Python fused loop's, so its rows are the stage loop's bit for bit
(tests/test_compiled_path.py, tests/test_fused_loop.py).

It returns REFUSED at whatever the Python loop would refuse (a failure of the plant
included: the stage loop then gives it its status and message) and SAMPLED after sampling
only, when asked (the last step, or a stop signal).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from unimoto.harness.plants.compiled import motorcycle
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

__all__ = ["DECIDED", "REFUSED", "SAMPLED", "control_step", "keep", "view_args"]

# The forbidden ground contacts of `failure()` are checked from MjData's contact list.
CHECKS_CONTACTS = True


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
    """Control step k (see the module's text). geoms: MjData's contact geom pairs (ncon x 2)
    of the last physics step, checked when `contacts`. spent (3,): seconds added to the
    controller, plant and estimator stages."""
    (m_addr, d_addr, xpos, xmat, xquat, qvel, qpos, ctrl, force, warn, unstable, allowed,
     ints, floats, sp, acts, bounds, x_buf, vel_buf, sat) = plant  # fmt: skip
    frame, rear, dr, steer, steps, clk = ints[0], ints[1], ints[2], ints[3], ints[4], ints[5]
    radius, half_width, sink, dt_phys, roll_limit = (
        floats[0], floats[1], floats[2], floats[3], floats[4],
    )  # fmt: skip
    a_x, a_vel, body_pos, body_quat, at_limit = run[1], run[2], run[3], run[4], run[5]
    u_noise, noisy = run[9], run[10]
    # sample: the plant's state and the failure checks of `failure()`, then the rows
    if contacts:
        for i in range(geoms.shape[0]):
            if not (allowed[geoms[i, 0]] and allowed[geoms[i, 1]]):
                return REFUSED
    for i in unstable:
        if warn[i] > 0:
            return REFUSED
    phi, finite = motorcycle.state(xpos, xmat, qvel, qpos, frame, rear, dr, steer, x_buf, vel_buf)
    if not finite or abs(phi) > roll_limit:
        return REFUSED
    a_x[k] = x_buf
    a_vel[k] = vel_buf
    body_pos[k] = xpos[1:]
    body_quat[k] = xquat[1:]
    xk = a_x[k]
    if last:
        return sampled(xk, run[6][k], floats[5])
    # estimate and control
    if decide(k, xk, run, sens, filt, ctl, floats[5], spent, clk, ts) != DECIDED:
        return REFUSED
    c1 = now(clk, ts)
    # advance, then the actuator limits at the period's end
    u = ctl[A_U][k]
    u_applied = u + u_noise[k] if noisy else u
    sp[0], sp[1], sp[2] = motorcycle.advance(
        m_addr, d_addr, ctrl, xmat, frame, radius, half_width, sink, sp[0], sp[1],
        float(u_applied[0]), float(u_applied[1]), dt_phys, steps, acts, force, bounds, sat,
    )  # fmt: skip
    at_limit[k, 0] = sat[0]
    at_limit[k, 1] = sat[1] or sat[2]
    c2 = now(clk, ts)
    spent[1] += c2 - c1
    predict(pred, filt, ctl, u)
    spent[2] += now(clk, ts) - c2
    return DECIDED


def view_args(plant: Any, steps: int) -> tuple[Any, ...]:
    """The plant tuple of `control_step` for a reset MuJoCo motorcycle plant taking `steps`
    physics steps a control period (views of its MjData, its indices and constants, its
    set-point state, its scratch buffers)."""
    import time

    from unimoto.harness.loop import DIVERGED_POSITION_M
    from unimoto.harness.plants.base import ROLL_LIMIT_RAD
    from unimoto.harness.plants.health import UNSTABLE_INDICES

    m, d, parts = plant.mjmodel, plant.mjdata, plant._parts
    ints = np.array(
        [parts.frame, parts.rear, parts.dof_root, parts.qpos["steer"], steps,
         time.CLOCK_MONOTONIC], dtype=np.int64,
    )  # fmt: skip
    floats = np.array(
        [plant._r, plant._w, plant._sink, float(m.opt.timestep), ROLL_LIMIT_RAD,
         DIVERGED_POSITION_M]
    )  # fmt: skip
    sp = np.array([plant._v_sp, plant._delta_sp, plant._r_roll])
    return (
        m._address, d._address, d.xpos, d.xmat, d.xquat, d.qvel, d.qpos, d.ctrl,
        d.actuator_force, d.warning.number, np.array(UNSTABLE_INDICES, dtype=np.int64),
        np.asarray(parts.allowed, dtype=np.bool_), ints, floats, sp, plant._acts,
        plant._bounds, np.empty(7), np.empty(2), np.zeros(3, dtype=np.bool_),
    )  # fmt: skip


def keep(plant: Any, view: tuple[Any, ...]) -> None:
    """Hand the plant what the kernel changed outside MjData: its set-points and rolling
    radius, and its caches marked stale."""
    sp = view[14]
    plant._v_sp, plant._delta_sp, plant._r_roll = float(sp[0]), float(sp[1]), float(sp[2])
    plant._fresh = plant._sat_fresh = False
    plant._kinematics = None
