"""The five stages of a control step, written once as kernels (models/kernel.py).

    sample    the true state, velocity and body poses of the plant at t_k
    check     a plant failure, or a vehicle far off its path, ends the run
    estimate  measure (the noise drawn beforehand), update the filter, test observability
    control   the controller's input and its per-step diagnostics
    advance   hold the input (plus input noise) on the plant for one period, then predict

`step.control_step` runs them all when every stage is built in (`step.control_steps` a
block of such steps in one compiled call); harness/loop.py runs them one by one around a
plugin. Each returns a code (harness/pipeline/codes.py) and the figures its failure needs.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from unimoto.estimators.observability import unobservable_at
from unimoto.harness.pipeline import codes
from unimoto.harness.pipeline.components import (
    control as controller_step,
)
from unimoto.harness.pipeline.components import (
    filter_belief,
    filter_predict,
    filter_update,
    filter_velocity,
)
from unimoto.harness.pipeline.log import Log
from unimoto.harness.plants import base as plant
from unimoto.models import vehicles
from unimoto.models.base import FloatArray
from unimoto.models.kernel import kernel
from unimoto.models.primitives import clock_gettime


class Sensors(NamedTuple):
    """The sensors as the stages read them (harness/sensors.py `Sensors`), with the noise of
    the run drawn beforehand, one row per control step, from the scenario's generators.

    idx, std, every, angle (k,): the measured states, their noise std, their period in
    control steps, whether each is an angle; noise (n_steps x k): standard normal draws.
    in_idx, in_std, in_every (k_in,), in_noise (n_steps x k_in): the same for the input
    channels (odometry, gyro), which replace the commanded input in the prediction.
    Sensor faults (harness/perturbations.py), all zero / False without them: lag (k,) the
    delay of each state channel in control steps; buf (depth x n): the ring buffer of the
    true states of the last depth = max(lag) + 1 steps (row k % depth holds step k);
    drop (n_steps x k): the samples lost (dropout); extra (n_steps x k): the error added
    to each sample (outliers), both indexed by the step the sample was taken.
    """

    idx: np.ndarray
    std: FloatArray
    every: np.ndarray
    angle: np.ndarray
    noise: FloatArray
    in_idx: np.ndarray
    in_std: FloatArray
    in_every: np.ndarray
    in_noise: FloatArray
    lag: np.ndarray
    buf: FloatArray
    drop: np.ndarray
    extra: FloatArray


class Run(NamedTuple):
    """What every stage of a run shares.

    code, prm: the paper model (models/vehicles.py); dt: the control period [s]; bound: the
    position error that counts as diverged [m]; C_obs (k x n): the measured rows of I (the
    observability test's C); obs_counts (n + 2,): the steps each state was unobservable,
    the smallest rank seen and the steps tested; u_prev (m,): the last input (the
    operating point of the observability test); u_noise (n_steps x m): the input noise,
    noisy: whether there is any; spent (4,): seconds in the plant, estimator,
    observability and controller stages; ts (2,) int64: the clock's scratch timespec.
    Actuator faults (harness/perturbations.py), all neutral without them (a run has one
    when its log keeps u_applied): act_lag (m,) int64 the delay of each input in control
    steps; act_gain (n_steps x m) the factor on each input at each step; act_stuck
    (n_steps x m) whether it holds its last applied value; act_u (m,): the input applied
    at the last step (the plant's initial input before the first).
    """

    code: int
    prm: FloatArray
    dt: float
    bound: float
    C_obs: FloatArray
    obs_counts: np.ndarray
    u_prev: FloatArray
    u_noise: FloatArray
    noisy: bool
    spent: FloatArray
    ts: np.ndarray
    act_lag: np.ndarray
    act_gain: FloatArray
    act_stuck: np.ndarray
    act_u: FloatArray


PLANT_S, ESTIMATOR_S, OBSERVABILITY_S, CONTROLLER_S = 0, 1, 2, 3


@kernel
def now(run: Run) -> float:
    """Seconds on the monotonic clock."""
    clock_gettime(1, run.ts.ctypes.data)
    return float(run.ts[0]) + 1e-9 * float(run.ts[1])


@kernel
def sample(k: int, p: object, log: Log, t: float) -> None:
    """Sample k at t: the true state, the planar velocity, the body poses."""
    log.t[k] = t
    plant.state(p, log.x[k], log.vel[k])
    if log.body_pos.shape[0]:
        plant.poses(p, log.body_pos[k], log.body_quat[k])


@kernel
def check(k: int, p: object, log: Log, run: Run) -> tuple[int, float, float]:
    """GO, or PLANT (its code and figure) or DIVERGED (the position error [m])."""
    code, figure = plant.failure(p)
    if code != 0:
        return codes.PLANT, float(code), figure
    dx, dy = log.x[k, 0] - log.x_ref[k, 0], log.x[k, 1] - log.x_ref[k, 1]
    err = np.hypot(dx, dy)
    if not err < run.bound:
        return codes.DIVERGED, err, 0.0
    return codes.GO, 0.0, 0.0


@kernel
def delivered(k: int, s: Sensors, c: int) -> int:
    """The step j whose sample channel c delivers at step k (j = k - lag[c], due at j, not
    dropped), or -1 when it delivers none."""
    j = k - s.lag[c]
    if j < 0 or j % s.every[c] != 0 or s.drop[j, c]:
        return -1
    return j


@kernel
def reading(s: Sensors, j: int, c: int) -> float:
    """Channel c's reading of the sample of step j: x_j[idx[c]] (from the ring buffer) plus
    its noise and outlier, angles wrapped."""
    v = s.buf[j % s.buf.shape[0], s.idx[c]] + s.noise[j, c] * s.std[c]
    if s.extra[j, c] != 0.0:
        v += s.extra[j, c]
    return vehicles.wrap(v) if s.angle[c] else v


@kernel
def measure(k: int, s: Sensors, x: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """(z, idx) delivered at step k (`sensors.Channels.sample`): for each channel c the
    `reading` of the sample of step j = k - lag[c] (x_j = x at step k itself without
    latency); none where the sample of j is not due or was dropped. Called once a step: it
    stores x in the buffer."""
    s.buf[k % s.buf.shape[0]] = x
    n_due = 0
    for c in range(len(s.idx)):
        if delivered(k, s, c) >= 0:
            n_due += 1
    z = np.empty(n_due)
    idx = np.empty(n_due, dtype=np.int64)
    i = 0
    for c in range(len(s.idx)):
        j = delivered(k, s, c)
        if j >= 0:
            z[i] = reading(s, j, c)
            idx[i] = s.idx[c]
            i += 1
    return z, idx


@kernel
def channels(k: int, s: Sensors, x: FloatArray, z: FloatArray, fresh: FloatArray) -> None:
    """`measure` by channel (harness/gym's observation): z[c] the reading channel c delivers
    at step k and fresh[c] 1.0, or z[c] left as it was and fresh[c] 0.0."""
    s.buf[k % s.buf.shape[0]] = x
    for c in range(len(s.idx)):
        j = delivered(k, s, c)
        fresh[c] = 0.0
        if j >= 0:
            z[c] = reading(s, j, c)
            fresh[c] = 1.0


@kernel
def estimate(k: int, f: object, s: Sensors, log: Log, run: Run) -> tuple[int, float, float]:
    """Measure, update the filter, record its rows, test observability at the estimate."""
    z, idx = measure(k, s, log.x[k])
    if log.x_prior.shape[0]:
        x, P = filter_belief(f)
        log.x_prior[k] = x
        log.P_prior[k] = P
        for j in range(len(idx)):
            log.z_meas[k, idx[j]] = z[j]
    status = filter_update(f, z, idx)
    if status != 0:
        return codes.FILTER, float(status), 0.0
    return belief(k, f, log, run)


@kernel
def belief(k: int, f: object, log: Log, run: Run) -> tuple[int, float, float]:
    """Record the filter's belief at step k, check it, and test observability there."""
    x, P = filter_belief(f)
    log.x_hat[k] = x
    if log.P_hat.shape[0]:
        log.P_hat[k] = P
    filter_velocity(f, log.vel_hat[k])
    for j in range(len(x)):
        if not np.isfinite(x[j]):
            return codes.ESTIMATE_NOT_FINITE, 0.0, 0.0
    c0 = now(run)
    observe(x, run)
    run.spent[OBSERVABILITY_S] += now(run) - c0
    return codes.GO, 0.0, 0.0


@kernel
def observe(x: FloatArray, run: Run) -> None:
    """The observability rank test at (x, u_prev), counted into run.obs_counts."""
    n = len(x)
    flags = unobservable_at(run.code, run.prm, x, run.u_prev, run.C_obs, 1e-9)
    missing = 0
    for j in range(n):
        if flags[j]:
            run.obs_counts[j] += 1
            missing += 1
    run.obs_counts[n] = min(run.obs_counts[n], n - missing)
    run.obs_counts[n + 1] += 1


@kernel
def control(k: int, c: object, f: object, log: Log, run: Run) -> tuple[int, float, float]:
    """The controller's input at step k from the belief (the filter's, or the true state),
    checked finite; the velocity the estimate implies where the filter has none."""
    if log.x_hat.shape[0]:
        x = filter_belief(f)[0].copy()
        vel = log.vel_hat[k].copy()
        have_vel = filter_velocity(f, vel)
    else:
        x = log.x[k].copy()
        vel = log.vel[k].copy()
        have_vel = True
    code, f1, f2 = controller_step(c, k, x, vel, have_vel, log)
    if code != codes.GO:
        return code, f1, f2
    u = log.u[k]
    for j in range(len(u)):
        if not np.isfinite(u[j]):
            return codes.INPUT_NOT_FINITE, 0.0, 0.0
    if log.x_hat.shape[0] and not have_vel:
        xd = vehicles.f(run.code, run.prm, x, u)
        log.vel_hat[k, 0] = xd[0]
        log.vel_hat[k, 1] = xd[1]
    return codes.GO, 0.0, 0.0


@kernel
def applied_input(k: int, log: Log, run: Run) -> FloatArray:
    """What the faulty actuators apply at step k: input j as commanded act_lag[j] steps
    before (u_ref at t = 0 before the first), times act_gain[k, j], or held at its last
    applied value where act_stuck[k, j]; recorded in log.u_applied."""
    m = len(run.act_lag)
    out = np.empty(m)
    for j in range(m):
        i = k - run.act_lag[j]
        v = log.u[i, j] if i >= 0 else log.u_ref[0, j]
        out[j] = run.act_u[j] if run.act_stuck[k, j] else v * run.act_gain[k, j]
    run.act_u[:] = out
    log.u_applied[k] = out
    return out


@kernel
def advance(k: int, p: object, log: Log, run: Run) -> None:
    """Hold u[k] plus the input noise on the plant for one period; its limits at the end."""
    u = applied_input(k, log, run) if log.u_applied.shape[0] else log.u[k].copy()
    if run.noisy:
        u = u + run.u_noise[k]
    plant.advance(p, u, run.dt)
    if log.at_limit.shape[0]:
        lim = np.zeros(len(u), dtype=np.bool_)
        if plant.at_limit(p, lim):
            log.at_limit[k] = lim
    run.u_prev[:] = log.u[k]


@kernel
def prediction_input(k: int, p: object, s: Sensors, u: FloatArray) -> FloatArray:
    """The input the filter predicts with: the command u, with the due input channels
    (odometry, gyro) measured on what the vehicle executed in their place."""
    out = u.copy()
    if len(s.in_idx):
        executed = np.empty(len(u))
        plant.measured_input(p, executed)
        for c in range(len(s.in_idx)):
            if k % s.in_every[c] == 0:
                out[s.in_idx[c]] = executed[s.in_idx[c]] + s.in_noise[k, c] * s.in_std[c]
    return out


@kernel
def predict(k: int, p: object, f: object, s: Sensors, log: Log, run: Run) -> tuple[int, float]:
    """The filter's time update over the period with `prediction_input`."""
    status = filter_predict(f, prediction_input(k, p, s, log.u[k]), run.dt)
    return (codes.GO, 0.0) if status == 0 else (codes.FILTER, float(status))
