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

import ctypes
import ctypes.util
from typing import Any

import llvmlite.binding as llvm
import numpy as np
from numba import types

from unimoto.controllers.compiled import fused
from unimoto.estimators.compiled import ekf, hinf_kf
from unimoto.harness.plants.compiled import motorcycle
from unimoto.models.base import FloatArray
from unimoto.models.compiled.jit import njit

DECIDED, REFUSED, SAMPLED = 0, 1, 2

_LIBC = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
llvm.add_symbol(
    "unimoto_clock_gettime", ctypes.cast(_LIBC.clock_gettime, ctypes.c_void_p).value or 0
)
_clock_gettime: Any = types.ExternalFunction(
    "unimoto_clock_gettime", types.int32(types.int32, types.intp)
)


@njit
def now(clock: int, ts: np.ndarray) -> float:
    """Seconds on the POSIX clock `clock` (ts: a scratch int64 (2,), timespec's layout)."""
    _clock_gettime(clock, ts.ctypes.data)
    return float(ts[0]) + 1e-9 * float(ts[1])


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
    of the last physics step, checked when `contacts`. spent (4,): seconds added to the
    controller, plant and estimator stages, and this step's fused-call time [us]."""
    (m_addr, d_addr, xpos, xmat, xquat, qvel, qpos, ctrl, force, warn, unstable, allowed,
     ints, floats, sp, acts, bounds, x_buf, vel_buf, sat) = plant  # fmt: skip
    frame, rear, dr, steer, steps, clk = ints[0], ints[1], ints[2], ints[3], ints[4], ints[5]
    radius, half_width, sink, dt_phys, roll_limit = (
        floats[0], floats[1], floats[2], floats[3], floats[4],
    )  # fmt: skip
    (t, a_x, a_vel, body_pos, body_quat, at_limit, x_ref, u_ff, noise, u_noise,
     noisy) = run  # fmt: skip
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
        dx, dy = xk[0] - x_ref[k, 0], xk[1] - x_ref[k, 1]
        return SAMPLED if np.hypot(dx, dy) < floats[5] else REFUSED
    # estimate and control
    s_idx, s_std, s_every, s_angle = sens
    kind, fx, fP, R_all, theta, W, C_obs, obs_counts = filt
    (code, prm, angles, ff, Q, r, rho, policy, margin, lo, hi, rules, P_prev, u_prev, cstate,
     x_hat, P_hat, x_prior, P_prior, z_meas, vel_hat, rho_used, feasible, P_ctrl, A_lin, B_lin,
     a_u, solve_us) = ctl  # fmt: skip
    c0 = now(clk, ts)
    status = fused.decide(
        k, xk, code, prm, angles, kind, fx, fP, s_idx, s_std, s_every, s_angle, noise[k],
        R_all, theta, W, C_obs, obs_counts, x_ref[k], u_ff[k], ff, Q, r, rho, policy, margin,
        lo, hi, rules, P_prev, u_prev, cstate, x_hat, P_hat, x_prior, P_prior, z_meas,
        vel_hat, rho_used, feasible, P_ctrl, A_lin, B_lin, a_u, floats[5],
    )  # fmt: skip
    c1 = now(clk, ts)
    if status != fused.DECIDED:
        return REFUSED
    solve_us[k] = (c1 - c0) * 1e6
    spent[0] += c1 - c0
    # advance, then the actuator limits at the period's end
    u = a_u[k]
    u_applied = u + u_noise[k] if noisy else u
    sp[0], sp[1], sp[2] = motorcycle.advance(
        m_addr, d_addr, ctrl, xmat, frame, radius, half_width, sink, sp[0], sp[1],
        float(u_applied[0]), float(u_applied[1]), dt_phys, steps, acts, force, bounds, sat,
    )  # fmt: skip
    at_limit[k, 0] = sat[0]
    at_limit[k, 1] = sat[1] or sat[2]
    c2 = now(clk, ts)
    spent[1] += c2 - c1
    # predict with the commanded input (no odometry on this path)
    p_kind, Q_pred, max_step, dt = pred
    if p_kind == fused.EKF:
        xn, Pn = ekf.predict(code, prm, angles, fx, fP, u, dt, Q_pred, max_step)
        fx[:] = xn
        fP[:, :] = Pn
    elif p_kind == fused.HINF_KF:
        xn, Pn = hinf_kf.predict(code, prm, angles, fx, fP, u, dt, Q_pred, max_step)
        fx[:] = xn
        fP[:, :] = Pn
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
