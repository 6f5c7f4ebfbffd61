"""One compiled call for everything the loop does between two plant advances.

`decide` is the stage loop's estimate and control stages (harness/loop.py) for the built-in
parts, in one kernel: measure (the noise drawn beforehand, same stream), fuse the
measurements in the EKF (eq. 7.64) or the H-infinity Kalman filter (eq. 7.115), test
observability at the estimate, run the H-infinity / LQR control step (eqs. 7.12-7.13,
7.102, 7.27; controllers/hinf.py `step`, on a record of the arguments), and write the
step's row of every run array. It calls the very kernels the stage loop calls, in the same
order on the same numbers, so its rows equal the stage loop's bit for bit
(tests/test_compiled_path.py).

A step the kernel does not decide itself returns REFUSED with nothing of the run ended:
a step the controller refuses (no P to hold, on_infeasible "error"), a
filter's refusal, a non-finite estimate or input, a position error beyond the divergence
bound. The caller then runs the whole run again on the stage loop, whose Python code gives
the reference implementation's outcome and message (harness/fused.py).
"""

from __future__ import annotations

import numpy as np

from unimoto.controllers import hinf, riccati
from unimoto.estimators.compiled import ekf, hinf_kf
from unimoto.estimators.compiled.observability import unobservable_at
from unimoto.models import vehicles
from unimoto.models.base import FloatArray
from unimoto.models.compiled.jit import njit

DECIDED = 0
REFUSED = 1

NO_FILTER = 0
EKF = 1
HINF_KF = 2

# The `rules` argument of `decide`: unread (the Riccati solver has one set of acceptance
# rules now); the slot keeps the callers' argument layout.
RULES = 1


@njit
def measure(
    k: int,
    x: FloatArray,
    idx: np.ndarray,
    std: FloatArray,
    every: np.ndarray,
    angle: np.ndarray,
    noise: FloatArray,
) -> tuple[FloatArray, np.ndarray, np.ndarray]:
    """(z, idx, rows) due at step k (`sensors.Channels.sample`; rows: their channel numbers)."""
    n_due = 0
    for c in range(len(idx)):
        if k % every[c] == 0:
            n_due += 1
    z = np.empty(n_due)
    i = np.empty(n_due, dtype=np.int64)
    rows = np.empty(n_due, dtype=np.int64)
    j = 0
    for c in range(len(idx)):
        if k % every[c] == 0:
            v = x[idx[c]] + noise[c] * std[c]
            z[j] = vehicles.wrap(v) if angle[c] else v
            i[j] = idx[c]
            rows[j] = c
            j += 1
    return z, i, rows


@njit
def decide(
    k: int,
    x: FloatArray,
    code: int,
    prm: FloatArray,
    angles: np.ndarray,
    # the filter: its kind, belief (updated in place) and sensors
    filt: int,
    fx: FloatArray,
    fP: FloatArray,
    s_idx: np.ndarray,
    s_std: FloatArray,
    s_every: np.ndarray,
    s_angle: np.ndarray,
    noise: FloatArray,
    R_all: FloatArray,
    theta: float,
    W: FloatArray,
    C_obs: FloatArray,
    obs_counts: np.ndarray,
    # the controller: its settings and state (P_prev, u_prev and cstate updated in place)
    x_ref: FloatArray,
    u_ff: FloatArray,
    feedforward: bool,
    Q: FloatArray,
    r: float,
    rho: float,
    policy: int,
    rho_margin: float,
    u_min: FloatArray,
    u_max: FloatArray,
    rules: int,
    P_prev: FloatArray,
    u_prev: FloatArray,
    cstate: FloatArray,
    # the run's arrays (filter rows of size 0 without a filter)
    x_hat: FloatArray,
    P_hat: FloatArray,
    x_prior: FloatArray,
    P_prior: FloatArray,
    z_meas: FloatArray,
    vel_hat: FloatArray,
    rho_used: FloatArray,
    feasible: np.ndarray,
    P_ctrl: FloatArray,
    A_lin: FloatArray,
    B_lin: FloatArray,
    u_out: FloatArray,
    diverged_m: float,
) -> int:
    """Step k from the true state x: DECIDED (rows written, u in u_out[k]) or REFUSED.

    cstate = (have_P, rho of P_prev); obs_counts (n + 1,): the steps each state was
    unobservable at, then the smallest rank seen.
    """
    dx, dy = x[0] - x_ref[0], x[1] - x_ref[1]
    if not np.hypot(dx, dy) < diverged_m:
        return REFUSED
    n = len(x)
    belief = x
    if filt != NO_FILTER:
        z, i, rows = measure(k, x, s_idx, s_std, s_every, s_angle, noise)
        x_prior[k] = fx
        P_prior[k] = fP
        for j in range(len(i)):
            z_meas[k, i[j]] = z[j]
        if len(i):
            R = np.empty((len(i), len(i)))
            for a in range(len(i)):
                for b in range(len(i)):
                    R[a, b] = R_all[rows[a], rows[b]]
            if filt == EKF:
                xn, Pn = ekf.update(angles, fx, fP, z, i, R)
            else:
                ok, xn, Pn = hinf_kf.update(angles, fx, fP, z, i, R, theta, W)
                if not ok:
                    return REFUSED
            fx[:] = xn
            fP[:, :] = Pn
        x_hat[k] = fx
        P_hat[k] = fP
        for j in range(n):
            if not np.isfinite(fx[j]):
                return REFUSED
        flags = unobservable_at(code, prm, fx, u_prev, C_obs, 1e-9)
        missing = 0
        for j in range(n):
            if flags[j]:
                obs_counts[j] += 1
                missing += 1
        obs_counts[n] = min(obs_counts[n], n - missing)
        belief = fx.copy()
    have_P = np.empty(1, dtype=np.bool_)
    have_P[0] = cstate[0] != 0.0
    rho_P = np.full(1, cstate[1])
    rec = hinf.HinfRecord(
        code, prm, angles, Q, np.zeros((n, 0)), True, r, rho, policy, rho_margin, riccati.FAST,
        riccati.TOL, feedforward, True, u_min, u_max, u_prev, P_prev, have_P, rho_P,
    )  # fmt: skip
    out = hinf.step(rec, belief, x_ref, u_ff)
    if out.status != hinf.DONE:
        return REFUSED
    u, P, rho_i, ok_rho, A, B = out.u, out.P, out.rho_used, out.feasible, out.A, out.B
    for j in range(len(u)):
        if not np.isfinite(u[j]):
            return REFUSED
    rho_used[k] = rho_i
    feasible[k] = ok_rho
    P_ctrl[k] = P
    A_lin[k] = A
    B_lin[k] = B
    u_out[k] = u
    if filt != NO_FILTER:
        vel_hat[k] = vehicles.f(code, prm, belief, u)[:2]
    P_prev[:, :] = P
    cstate[0] = 1.0
    cstate[1] = rho_i
    u_prev[:] = u
    return DECIDED
