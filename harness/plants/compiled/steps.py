"""The parts that every whole-step kernel of a compiled plant shares (motorcycle_step.py,
unicycle_step.py): the clock, the decision with its timing, and the filter's prediction.

They are the Python fused loop's (harness/fused.py, `_python_steps`) in the same order
and with the same numbers, so a whole-step kernel's rows are the stage loop's bit for bit.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from typing import Any

import llvmlite.binding as llvm
import numpy as np
from numba import types

from unimoto.controllers.compiled import fused
from unimoto.estimators import ekf, hinf_kf
from unimoto.models.base import FloatArray
from unimoto.models.compiled.jit import njit

# What a whole-step kernel returns: the step decided and taken, a step the Python loop
# would not take (the stage loop then runs the scenario), or the state sampled only.
DECIDED, REFUSED, SAMPLED = 0, 1, 2
# Where the decided inputs (a_u, N x m) sit in the controller's tuple `ctl`.
A_U = 26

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
def sampled(xk: FloatArray, x_ref: FloatArray, bound: float) -> int:
    """The verdict on a last sample (the run's end, or a stop signal): SAMPLED while the
    position error is below the divergence bound [m], else REFUSED."""
    dx, dy = xk[0] - x_ref[0], xk[1] - x_ref[1]
    return SAMPLED if np.hypot(dx, dy) < bound else REFUSED


@njit
def decide(
    k: int,
    xk: FloatArray,
    run: Any,
    sens: Any,
    filt: Any,
    ctl: Any,
    bound: float,
    spent: FloatArray,
    clk: int,
    ts: np.ndarray,
) -> int:
    """The fused kernel's decision on sample xk of step k (controllers/compiled/fused.py):
    DECIDED (the input in ctl's a_u[k]) or REFUSED; its time goes to spent[0] and to
    solve_us[k]."""
    x_ref, u_ff, noise = run[6], run[7], run[8]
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
        vel_hat, rho_used, feasible, P_ctrl, A_lin, B_lin, a_u, bound,
    )  # fmt: skip
    c1 = now(clk, ts)
    if status != fused.DECIDED:
        return REFUSED
    solve_us[k] = (c1 - c0) * 1e6
    spent[0] += c1 - c0
    return DECIDED


@njit
def predict(pred: Any, filt: Any, ctl: Any, u: FloatArray) -> None:
    """The filter's prediction with the commanded input u (no odometry on these paths),
    written into its belief in place."""
    p_kind, Q_pred, max_step, dt = pred
    fx, fP = filt[1], filt[2]
    code, prm, angles = ctl[0], ctl[1], ctl[2]
    if p_kind == fused.EKF:
        xn, Pn = ekf.predict_belief(code, prm, angles, fx, fP, u, dt, Q_pred, max_step)
        fx[:] = xn
        fP[:, :] = Pn
    elif p_kind == fused.HINF_KF:
        xn, Pn = hinf_kf.predict_belief(code, prm, angles, fx, fP, u, dt, Q_pred, max_step)
        fx[:] = xn
        fP[:, :] = Pn
