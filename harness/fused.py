"""The fused loop: the stage loop's control steps with one compiled call each.

When the controller is the built-in H-infinity or LQR one and the estimator none, the EKF
or the H-infinity Kalman filter (their compiled twins, harness/compiled.py), everything
between two plant advances is one kernel call (controllers/compiled/fused.py); Python
reads and advances the plant and runs the filter's prediction (`_python_steps`). On the
compiled MuJoCo plants (the motorcycle's, the unicycle's) the whole control step, plant and
prediction included, is one kernel (harness/plants/compiled/motorcycle_step.py and
unicycle_step.py, `_kernel_steps`). The noise of
the sensors and of the inputs is drawn beforehand from the same generators, in the same
order (a generator's draws do not depend on how they are grouped), so the run's arrays
equal the stage loop's bit for bit.

The fused loop decides only the runs that reach their duration or are stopped by a
signal. At the first step it does not decide (a plant failure, a step the kernel refuses)
it raises `Refused`, and the caller runs the scenario again on the stage loop from the
start: the same seeds give the same steps up to there, and the reference code then gives
the failure its status and message. A failing run therefore costs its steps twice.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from unimoto.harness.build import Setup

if TYPE_CHECKING:
    from unimoto.harness.loop import Failure, _Run


class Refused(Exception):
    """The fused loop met a step it does not decide; run the scenario on the stage loop."""


def eligible(setup: Setup) -> bool:
    """Whether the fused loop runs this (compiled) setup: a compiled H-infinity or LQR
    controller, and no estimator or a compiled EKF or H-infinity KF with sensors that
    measure distinct states."""
    from unimoto.controllers.hinf import HinfController, LqrController
    from unimoto.estimators.compiled.ekf import CompiledEKF
    from unimoto.estimators.compiled.hinf_kf import CompiledHInfinityKF

    ctl = setup.controller
    if type(ctl) not in (HinfController, LqrController):
        return False
    assert isinstance(ctl, HinfController)
    if ctl.backend != "compiled" or ctl.model.code < 0 or ctl.L is not None:
        return False
    if ctl.solver != "fast":
        return False
    est = setup.estimator
    if est is None:
        return True
    if type(est) not in (CompiledEKF, CompiledHInfinityKF) or setup.sensors is None:
        return False
    idx = setup.sensors.idx
    return len(set(idx.tolist())) == len(idx)


def _filter_of(est: Any) -> tuple[int, Any, Any]:
    """(kind, x, P) of a compiled filter: copies of its belief, updated by the kernel."""
    from unimoto.controllers.compiled import fused
    from unimoto.estimators.compiled.ekf import CompiledEKF

    if est is None:
        return fused.NO_FILTER, np.zeros(0), np.zeros((0, 0))
    b = est.belief
    kind = fused.EKF if isinstance(est, CompiledEKF) else fused.HINF_KF
    return kind, np.array(b.x, dtype=np.float64), np.array(b.P, dtype=np.float64)


def _store_filter(est: Any, x: Any, P: Any) -> None:
    """Hand the kernel's belief back to the filter object (finish() reads it)."""
    from unimoto.estimators.compiled.ekf import CompiledEKF

    if isinstance(est, CompiledEKF):
        est._kf.x, est._kf.P = x.copy(), P.copy()
    else:
        est._x, est._P = x.copy(), P.copy()


def run_fused(run: _Run, bar: Any = None) -> Failure | None:
    """Run the started `run` (harness/loop.py) to its duration: None, or the Failure of a
    signal. Raises Refused at a step the fused loop does not decide. bar: a progress bar
    (tqdm) to advance by one per step, or None."""
    from unimoto.controllers.compiled import fused
    from unimoto.estimators.ekf import meas_noise
    from unimoto.models.errors import EstimatorError

    setup, a, n_steps, dt = run.setup, run.arrays, run.n_steps, run.dt
    plant, est, sensors, ctl = setup.plant, setup.estimator, setup.sensors, setup.controller
    model = setup.model
    n, m = model.n, model.m
    ctrl: Any = ctl
    N = n_steps + 1
    t = np.arange(N, dtype=np.float64) * dt  # k * dt, as the stage loop's t
    # The reference rows the stage loop looks up at each step.
    ref = run.ref
    lead = ctrl.feedforward_lead if ctrl.feedforward else 0.0
    x_ref, u_ref = ref.rows(t)
    u_ff = u_ref if lead == 0.0 else ref.rows(t + lead)[1]
    a.x_ref[:] = x_ref
    a.u_ref[:] = u_ref
    # The noise, drawn as the stage loop draws it: one row per step from each generator.
    kind, fx, fP = _filter_of(est)
    if kind != fused.NO_FILTER:
        assert sensors is not None and a.x_hat is not None
        ch = sensors.state
        noise = run.rng_sensors.standard_normal((n_steps, len(ch.idx)))
        try:
            R_all = meas_noise(est.meas_std, ch.idx, model.state_names)  # type: ignore[union-attr]
        except EstimatorError:
            raise Refused from None
        s_idx = ch.idx.astype(np.int64)
        s_every, s_angle, s_std = ch.every.astype(np.int64), ch.angle, ch.std
        theta = float(getattr(est, "theta", 0.0))
        W = np.ascontiguousarray(getattr(est, "W", np.eye(n)), dtype=np.float64)
        C_obs = np.ascontiguousarray(run.C_measured)
        rows = (a.x_hat, a.P_hat, a.x_prior, a.P_prior, a.z_meas, a.vel_hat)
        Q_pred = est._inputs.Q(float(dt))  # type: ignore[union-attr]
        max_step = float(est.max_step)  # type: ignore[union-attr]
        odometry = len(sensors.inputs.idx) > 0
    else:
        noise = np.zeros((n_steps, 0))
        R_all = np.zeros((0, 0))
        s_idx = s_every = np.zeros(0, dtype=np.int64)
        s_angle, s_std = np.zeros(0, dtype=bool), np.zeros(0)
        theta, W, C_obs = 0.0, np.zeros((n, n)), np.zeros((0, n))
        Q_pred, max_step = np.zeros((n, n)), 0.0  # no prediction without a filter
        rows = (np.zeros((0, n)), np.zeros((0, n, n)), np.zeros((0, n)), np.zeros((0, n, n)),
                np.zeros((0, n)), np.zeros((0, 2)))  # fmt: skip
        odometry = False
    u_noise = None
    if run.input_noise is not None:
        u_noise = run.rng_disturbance.standard_normal((n_steps, m)) * run.input_noise
    obs_counts = np.zeros(n + 1, dtype=np.int64)
    obs_counts[n] = n
    # The kernel's argument types are fixed (harness/compiled.py warms that one signature).
    f64 = np.float64
    rec = ctrl.record  # controllers/hinf.py HinfRecord, as reset made it
    code, prm, angles = int(rec.code), rec.prm, rec.angles
    P_prev = np.array(ctrl.Q, dtype=f64)
    u_prev = np.array(rec.u_prev, dtype=f64)
    cstate = np.array([0.0, np.nan])
    Q, r, rho = np.ascontiguousarray(ctrl.Q, f64), float(ctrl.r), float(ctrl.rho)
    policy, margin = int(rec.policy), float(ctrl.rho_margin)
    lo, hi = rec.u_min, rec.u_max
    ff = bool(ctrl.feedforward)
    assert a.P_ctrl is not None and a.A_lin is not None and a.B_lin is not None
    # The arguments of a step, packed as the motorcycle kernel takes them.
    ctl_args = (code, prm, angles, ff, Q, r, rho, policy, margin, lo, hi, fused.RULES, P_prev,
                u_prev, cstate, *rows, a.rho_used, a.feasible, a.P_ctrl, a.A_lin, a.B_lin, a.u,
                a.solve_us)  # fmt: skip
    filt = (kind, fx, fP, R_all, theta, W, C_obs, obs_counts)
    pred = (kind, Q_pred, max_step, dt)
    sens = (s_idx, s_std, s_every, s_angle)
    noisy = u_noise is not None
    steps = (t, a.x, a.vel, a.body_pos, a.body_quat, a.at_limit, x_ref, u_ff, noise,
             u_noise if noisy else np.zeros((n_steps, m)), noisy)  # fmt: skip
    whole = a.body_pos is not None and a.at_limit is not None and not odometry
    kernel = step_kernel(plant) if whole else None
    if kernel is None:
        failure = _python_steps(run, bar, sens, filt, ctl_args, pred, steps)
    else:
        failure = _kernel_steps(kernel, run, bar, sens, filt, ctl_args, pred, steps)
        run.plant_kernel = True
    run.u_prev = u_prev
    if kind != fused.NO_FILTER:
        run.obs.rank_min = int(obs_counts[n])
        run.obs.checks = run.count - 1
        run.obs.steps = {
            nm: int(c) for nm, c in zip(model.state_names, obs_counts[:n], strict=True) if c
        }
        _store_filter(est, fx, fP)
    return failure


def _python_steps(
    run: _Run, bar: Any, sens: Any, filt: Any, ctl: Any, pred: Any, steps: Any
) -> Failure | None:
    """The steps of `run_fused` with the plant in Python: per step, the plant's state and
    checks, the fused kernel, the plant's advance, the filter's prediction (with the input
    the sensors report, odometry included)."""
    from unimoto.controllers.compiled import fused
    from unimoto.harness.loop import DIVERGED_POSITION_M, Failure

    plant, sensors, a = run.setup.plant, run.setup.sensors, run.arrays
    n_steps, spent, stop, clock = run.n_steps, run.spent, run.stop, time.perf_counter
    t, _, _, _, _, at_limit, x_ref, u_ff, noise, u_noise, noisy = steps
    kind, fx, fP, R_all, theta, W, C_obs, obs_counts = filt
    code, prm, angles = ctl[0], ctl[1], ctl[2]
    _, Q_pred, max_step, dt = pred
    predict = fused_predict(kind) if kind != fused.NO_FILTER else None
    odometry = sensors is not None and len(sensors.inputs.idx) > 0
    poses = a.body_pos is not None and a.body_quat is not None
    decide, tail = fused.decide, ctl[3:-1]  # the controller's arguments after u_ff
    for k in range(n_steps + 1):
        xk = np.ascontiguousarray(plant.state(), dtype=np.float64)
        a.t[k] = t[k]
        a.x[k] = xk
        a.vel[k] = plant.planar_velocity()
        if poses:
            a.body_pos[k], a.body_quat[k] = plant.body_poses()  # type: ignore[index, misc]
        run.count = k + 1
        if plant.failure() is not None:
            raise Refused
        if stop is not None and stop.signum is not None:
            run.stop_seen = k
            # The stage loop's checks before this one passed: the plant is up and the
            # position error below the bound (checked here, as the kernel does).
            if not np.hypot(*(xk[:2] - x_ref[k][:2])) < DIVERGED_POSITION_M:
                raise Refused
            return Failure("interrupted", f"stopped by signal {stop.signum}", float(t[k]))
        if k == n_steps:
            break
        c0 = clock()
        status = _decide(
            decide, k, xk, code, prm, angles, kind, fx, fP, *sens, noise[k], R_all, theta, W, C_obs,
            obs_counts, x_ref[k], u_ff[k], *tail, DIVERGED_POSITION_M,
        )  # fmt: skip
        c1 = clock()
        if status != fused.DECIDED:
            raise Refused
        a.solve_us[k] = (c1 - c0) * 1e6
        spent["controller_s"] += c1 - c0
        u = a.u[k]
        plant.advance(u + u_noise[k] if noisy else u, dt)
        c2 = clock()
        spent["plant_s"] += c2 - c1
        if at_limit is not None:
            lim = plant.at_limit()
            if lim is not None:
                at_limit[k] = lim
        if predict is not None:
            assert sensors is not None
            u_pred = u
            if odometry:
                u_pred = sensors.input_for_prediction(
                    u, plant.measured_input(), k, run.rng_odometry
                )
            xn, Pn = predict(code, prm, angles, fx, fP, u_pred, dt, Q_pred, max_step)
            fx[:], fP[:, :] = xn, Pn
            spent["estimator_s"] += clock() - c2
        if bar is not None:
            bar.update(1)
    return None


def step_kernel(plant: Any) -> Any:
    """The whole-step kernel module of `plant` (harness/plants/compiled: motorcycle_step,
    unicycle_step) when it is a MuJoCo plant on the compiled path, else None."""
    from unimoto.harness import compiled
    from unimoto.harness.plants.motorcycle.plant import MujocoMotorcyclePlant
    from unimoto.harness.plants.unicycle import MujocoUnicyclePlant

    if type(plant) is MujocoMotorcyclePlant and plant.compiled:
        from unimoto.harness.plants.compiled import motorcycle_step

        return motorcycle_step
    if type(plant) is MujocoUnicyclePlant and compiled.enabled():
        from unimoto.harness.plants.compiled import unicycle_step

        return unicycle_step
    return None


def _kernel_steps(
    kernel: Any, run: _Run, bar: Any, sens: Any, filt: Any, ctl: Any, pred: Any, rows: Any
) -> Failure | None:
    """The steps of `run_fused` on a compiled MuJoCo plant: one call each of its whole-step
    kernel (`step_kernel`); Python reads MuJoCo's contact list where the plant checks it
    (its length changes every step), the stop flag, and moves the progress bar."""
    from unimoto.harness.loop import Failure

    plant: Any = run.setup.plant
    contacts = kernel.CHECKS_CONTACTS
    d = plant.mjdata if contacts else None  # the motorcycle's MjData: it checks contacts
    view = kernel.view_args(plant, max(1, round(run.dt / plant.timestep)))
    spent, ts = np.zeros(3), np.zeros(2, dtype=np.int64)
    stop, n_steps, t = run.stop, run.n_steps, rows[0]
    run.arrays.t[:] = t
    step, refused = kernel.control_step, kernel.REFUSED
    geoms = np.zeros((0, 2), dtype=np.int32)
    failure: Failure | None = None
    try:
        for k in range(n_steps + 1):
            stop_now = stop is not None and stop.signum is not None
            if stop_now:
                run.stop_seen = k
            last = stop_now or k == n_steps
            if d is not None:
                # A contiguous copy: one layout, so one compiled signature, whatever ncon is.
                geoms = np.ascontiguousarray(d.contact.geom)
            status = step(k, last, k > 0, geoms, view, rows, sens, filt, ctl, pred, spent, ts)
            run.count = k + 1
            if status == refused:
                raise Refused
            if stop_now:
                assert stop is not None
                failure = Failure("interrupted", f"stopped by signal {stop.signum}", float(t[k]))
                break
            if last:
                break
            if bar is not None:
                bar.update(1)
    finally:
        kernel.keep(plant, view)
        for key, s in zip(("controller_s", "plant_s", "estimator_s"), spent, strict=True):
            run.spent[key] += float(s)
    return failure


def _decide(decide: Any, *args: Any) -> int:
    """The fused kernel's verdict; an exception inside it (a singular matrix) is a refusal."""
    try:
        return int(decide(*args))
    except Exception:  # noqa: BLE001  (the stage loop gives it its status and message)
        return 1  # controllers/compiled/fused.py's REFUSED


def fused_predict(kind: int) -> Any:
    """The compiled predict of the filter kind (ekf or hinf_kf), as the filters call it."""
    from unimoto.controllers.compiled import fused
    from unimoto.estimators.compiled import ekf, hinf_kf

    return ekf.predict if kind == fused.EKF else hinf_kf.predict
