"""The run loop: plant -> sensors -> estimator -> controller -> plant, at the control rate.

`run(scenario=..., out_dir=...)` always leaves three files behind, each written
under a temporary name and renamed when complete: the recording (.rrd), the
arrays (.npz) and, last, the metrics (.json). A run that fails (the vehicle
falls, the Riccati equation is infeasible with on_infeasible: error, the state
goes NaN, the process is interrupted) still writes all three, and the metrics
say what happened.
"""

from __future__ import annotations

import json
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from unimoto.estimators.observability import unobservable_states
from unimoto.harness.build import Setup, build
from unimoto.harness.output import metrics as metrics_mod
from unimoto.harness.output.arrays import RunArrays, save_arrays
from unimoto.harness.output.atomic import write_atomic, write_text_atomic
from unimoto.harness.references.table import TabulatedReference
from unimoto.harness.scenario import Scenario, to_yaml
from unimoto.models.base import Model
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError, RiccatiInfeasible, ScenarioError

# Position error [m] beyond which a run is called diverged.
DIVERGED_POSITION_M = 100.0


@dataclass
class StopFlag:
    """Set by a signal handler; the loop checks it once per control step."""

    signum: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum


@dataclass
class Outcome:
    metrics: dict[str, Any]
    json_path: Path
    rrd_path: Path
    npz_path: Path
    arrays: RunArrays = field(repr=False)


def _observability_warning(
    model: Model, C: np.ndarray, x: np.ndarray, u: np.ndarray
) -> tuple[int, tuple[str, ...]]:
    """(rank, unobservable state names) of the model linearized at (x, u), measured by C."""
    A, _ = model.jacobians(x, u)
    missing = unobservable_states(A, C, model.state_names)
    return model.n - len(missing), missing


def simulate(
    scn: Scenario, setup: Setup, *, stop: StopFlag | None = None, progress: bool = False
) -> tuple[RunArrays, str, str, dict[str, Any]]:
    """Run the loop. Returns (arrays, status, message, extra metrics)."""
    model, plant, ctrl = setup.model, setup.plant, setup.controller
    dt = 1.0 / scn.controller.rate_hz
    n_steps = int(round(scn.duration / dt))
    ref = TabulatedReference(setup.reference, dt=dt, n_steps=n_steps)  # type: ignore[arg-type]
    est = setup.estimator
    n_bodies = len(plant.body_names)
    arrays = RunArrays.allocate(
        n_steps,
        model.state_names,
        model.input_names,
        with_estimate=est is not None,
        n_bodies=n_bodies,
    )
    arrays.body_names = plant.body_names
    arrays.geoms = plant.geoms
    arrays.angle_states = model.angle_states

    seeds = np.random.SeedSequence(scn.seed).spawn(3)
    rng_sensors = np.random.default_rng(seeds[0])
    rng_disturbance = np.random.default_rng(seeds[1])
    rng_odometry = np.random.default_rng(seeds[2])
    input_noise = scn.disturbance.input_noise_std

    x_ref0 = np.asarray(ref.state(0.0), dtype=np.float64)
    u0 = np.asarray(ref.input(0.0), dtype=np.float64)
    x0 = x_ref0.copy()
    for name, off in scn.initial_error.items():
        x0[model.index(name)] += off
    plant.reset(x0, u0)
    ctrl.reset(u0)
    if est is not None:
        est.reset(x_ref0, np.eye(model.n) * scn.estimator.initial_std**2)

    status, message = "ok", ""
    extra: dict[str, Any] = {}
    obs_rank_min = model.n
    unobservable_steps = dict.fromkeys(model.state_names, 0)
    # Rows of the identity for the measured states: the C of the observability check.
    C_measured = np.eye(model.n)[setup.sensors.idx if setup.sensors is not None else []]
    checks = 0
    u_prev = u0
    bar = None
    if progress:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked

        bar = tqdm(total=n_steps, unit="step", desc=scn.name or "run", leave=False)
    count = 0
    # Wall time per stage of the loop (the benchmark's profile).
    spent = dict.fromkeys(("plant_s", "estimator_s", "observability_s", "controller_s"), 0.0)
    clock = time.perf_counter
    wall0 = clock()
    try:
        for k in range(n_steps + 1):
            t = k * dt
            x = plant.state()
            arrays.t[k] = t
            arrays.x[k] = x
            arrays.x_ref[k] = ref.state(t)
            arrays.u_ref[k] = ref.input(t)
            arrays.vel[k] = plant.planar_velocity()
            poses = plant.body_poses()
            if poses is not None and arrays.body_pos is not None and arrays.body_quat is not None:
                arrays.body_pos[k], arrays.body_quat[k] = poses
            count = k + 1
            why = plant.failure()
            if why is not None:
                status = "diverged" if "finite" in why else "fell"
                message = f"{why} at t = {t:.3f} s"
                extra["failed_at_s"] = t
                break
            pos_err = np.hypot(*(x[:2] - arrays.x_ref[k][:2]))
            if not pos_err < DIVERGED_POSITION_M:
                status, message = "diverged", f"position error {pos_err:.3g} m at t = {t:.3f} s"
                extra["failed_at_s"] = t
                break
            if stop is not None and stop.signum is not None:
                status = "interrupted"
                message = f"stopped by signal {stop.signum} at t = {t:.3f} s"
                break
            if k == n_steps:
                break
            if est is not None:
                assert setup.sensors is not None
                z, idx = setup.sensors.measure(x, k, rng_sensors)
                c0 = clock()
                belief = est.update(z, idx)
                spent["estimator_s"] += clock() - c0
                arrays.x_hat[k] = belief.x  # type: ignore[index]
                if belief.velocity is not None:
                    arrays.vel_hat[k] = belief.velocity  # type: ignore[index]
                if not np.all(np.isfinite(belief.x)):
                    status = "diverged"
                    message = f"the {scn.estimator.kind} estimate is not finite at t = {t:.3f} s"
                    extra["failed_at_s"] = t
                    break
                c0 = clock()
                rank, missing = _observability_warning(model, C_measured, belief.x, u_prev)
                spent["observability_s"] += clock() - c0
                obs_rank_min = min(obs_rank_min, rank)
                checks += 1
                for name in missing:
                    unobservable_steps[name] += 1
            else:
                belief = Belief.exact(x, velocity=arrays.vel[k])
            c0 = clock()
            u = np.asarray(ctrl(t, belief, ref), dtype=np.float64)
            spent["controller_s"] += clock() - c0
            info = ctrl.info
            arrays.rho_used[k] = info.rho_used
            arrays.solve_us[k] = info.solve_us
            arrays.feasible[k] = info.feasible
            arrays.singular[k] = info.singular
            if not np.all(np.isfinite(u)):
                status, message = (
                    "diverged",
                    f"controller returned a non-finite input at t = {t:.3f} s",
                )
                extra["failed_at_s"] = t
                break
            arrays.u[k] = u
            if est is not None and belief.velocity is None:
                # Filters on the paper's state carry no velocity: the one the estimate and
                # the applied input imply (Figs. 7.9 / 7.20 compare it with the truth).
                arrays.vel_hat[k] = model.f(belief.x, u)[:2]  # type: ignore[index]
            u_applied = u
            if input_noise is not None:
                u_applied = u + rng_disturbance.standard_normal(model.m) * np.asarray(input_noise)
            c0 = clock()
            plant.advance(u_applied, dt)
            spent["plant_s"] += clock() - c0
            if est is not None:
                assert setup.sensors is not None
                u_pred = setup.sensors.input_for_prediction(
                    u, plant.measured_input(), k, rng_odometry
                )
                c0 = clock()
                est.predict(u_pred, dt)
                spent["estimator_s"] += clock() - c0
            u_prev = u
            if bar is not None:
                bar.update(1)
    except (RiccatiInfeasible, EstimatorError, FloatingPointError, np.linalg.LinAlgError) as exc:
        t_fail = float(arrays.t[count - 1]) if count else 0.0
        extra["failed_at_s"] = t_fail
        if isinstance(exc, RiccatiInfeasible):
            status, what = "infeasible", str(exc)
        elif isinstance(exc, EstimatorError):  # e.g. an H-infinity theta no longer admissible
            status, what = "diverged", f"estimator: {exc}"
        else:
            status, what = "diverged", f"{type(exc).__name__}: {exc}"
        message = f"{what} at t = {t_fail:.3f} s"
    finally:
        if bar is not None:
            bar.close()
    extra["loop_wall_s"] = time.perf_counter() - wall0
    extra["stage_s"] = spent
    # The last sample carries the state only; its input is held from the step before.
    if count and not np.all(np.isfinite(arrays.u[count - 1])):
        arrays.u[count - 1] = arrays.u[count - 2] if count > 1 else arrays.u_ref[count - 1]
    if est is not None and count:
        b = est.belief
        if not np.all(np.isfinite(arrays.x_hat[count - 1])):  # type: ignore[index]
            arrays.x_hat[count - 1] = b.x  # type: ignore[index]
            if b.velocity is not None:
                arrays.vel_hat[count - 1] = b.velocity  # type: ignore[index]
            elif count > 1:
                arrays.vel_hat[count - 1] = model.f(b.x, arrays.u[count - 1])[:2]  # type: ignore[index]
    if est is not None:
        extra["observability"] = {
            "rank_min": int(obs_rank_min),
            # States unobservable at most of the checked steps (a configuration that cannot
            # see them), and the fraction of steps each state was unobservable.
            "unobservable": [n for n, c in unobservable_steps.items() if checks and c > checks / 2],
            "unobservable_fraction": {
                n: c / checks for n, c in unobservable_steps.items() if checks and c
            },
        }
    singular = getattr(ctrl, "singular_events", None)
    if callable(singular):
        extra["singular_events"] = int(singular())
    return arrays.trimmed(count), status, message, extra


def run(
    *,
    scenario: Scenario,
    out_dir: Path,
    stop: StopFlag | None = None,
    progress: bool = False,
    source: str = "",
) -> Outcome:
    """Build, simulate and write the outputs of one scenario.

    A scenario that validates but cannot be built (bad waypoints, an estimator
    that refuses its settings) raises ScenarioError naming `source`, before any
    output is written.
    """
    from unimoto.harness.output.recording import write_recording

    name = scenario.name or "run"
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path = out_dir / f"{name}.json"
    rrd_path = out_dir / f"{name}.rrd"
    npz_path = out_dir / f"{name}.npz"
    wall0 = time.perf_counter()
    try:
        setup = build(scenario)
    except (ValueError, EstimatorError) as exc:
        raise ScenarioError(f"{source or name}: {exc}") from None
    old_err = np.seterr(all="ignore")
    try:
        arrays, status, message, extra = simulate(scenario, setup, stop=stop, progress=progress)
    finally:
        np.seterr(**old_err)
    m = metrics_mod.tracking_metrics(setup.model, arrays, duration=scenario.duration)
    warnings: list[str] = []
    obs = extra.get("observability")
    if obs and obs["unobservable"]:
        names = ", ".join(obs["unobservable"])
        chans = ", ".join(scenario.estimator.measure)
        warnings.append(
            f"unobservable with measured channels [{chans}]: {names} "
            "(the observability matrix of the linearized model is rank deficient)"
        )
    metrics: dict[str, Any] = {
        "scenario": name,
        "vehicle": scenario.vehicle,
        "plant": scenario.plant.kind,
        "controller": scenario.controller.kind,
        "estimator": scenario.estimator.kind,
        "seed": scenario.seed,
        "status": status,
        "message": message,
        "sim_time_s": float(arrays.t[-1]) if len(arrays.t) else 0.0,
        # Until the recording: the copy in the .rrd has this; the JSON the whole run's.
        "wall_time_s": time.perf_counter() - wall0,
        **m,
        "riccati": metrics_mod.riccati_metrics(arrays),
        **{k: v for k, v in extra.items() if k not in ("loop_wall_s", "stage_s")},
        "warnings": warnings,
        "recording": str(rrd_path),
        "arrays": str(npz_path),
    }
    loop_wall = extra["loop_wall_s"]
    rec_s = write_recording(
        rrd_path, arrays, scenario_yaml=to_yaml(scenario), metrics=metrics_mod.clean(metrics)
    )
    write_atomic(npz_path, lambda tmp: save_arrays(tmp, arrays))
    metrics["wall_time_s"] = time.perf_counter() - wall0
    metrics["timing"] = {"loop_s": loop_wall, **extra["stage_s"], "recording_s": rec_s}
    metrics = metrics_mod.clean(metrics)
    write_text_atomic(json_path, json.dumps(metrics, indent=2) + "\n")
    return Outcome(metrics, json_path, rrd_path, npz_path, arrays)


def install_signal_handlers() -> StopFlag:
    """SIGINT/SIGTERM stop the loop at the next step; outputs are still written."""
    flag = StopFlag()
    signal.signal(signal.SIGINT, flag)
    signal.signal(signal.SIGTERM, flag)
    return flag


def exit_code(status: str, stop: StopFlag | None) -> int:
    if status == "interrupted" and stop is not None and stop.signum is not None:
        return 128 + stop.signum
    return 0 if status == "ok" else 1
