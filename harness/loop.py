"""The loop: plant -> sensors -> estimator -> controller -> plant, at the control rate.

`simulate` runs one built scenario and returns a frozen `LoopResult`. Each control step
is the same handful of stages (README.md, Layout):

    sample    record the true state, the reference and the plant's poses at t_k
    check     end the run if the plant failed, the vehicle left the path or a signal came
    estimate  measure, update the filter, check observability (or hand on the truth)
    control   the controller's input, with its per-step diagnostics
    advance   hold the input (plus input noise) on the plant for one period, then predict

A stage that ends the run returns a `Failure` (a status and a reason); an exception of a
known kind raised inside a stage is turned into one by `failure_of`. No decision depends on
the wording of a message.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from unimoto.estimators.observability import unobservable_states
from unimoto.harness import compiled, fused
from unimoto.harness.build import Setup
from unimoto.harness.output.arrays import RunArrays
from unimoto.harness.plugins import ControllerPlugin, DiagnosticSeries, EstimatorPlugin, PluginError
from unimoto.harness.references.table import TabulatedReference
from unimoto.harness.scenario import Scenario
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError, RiccatiInfeasible

# Position error [m] beyond which a run is called diverged.
DIVERGED_POSITION_M = 100.0

# plugin_error: a plugin (unimoto.harness.plugins) raised, or returned an unusable value.
Status = Literal["ok", "fell", "diverged", "infeasible", "interrupted", "plugin_error"]


@dataclass
class StopFlag:
    """Set by a signal handler; the loop checks it once per control step."""

    signum: int | None = None

    def __call__(self, signum: int, frame: object) -> None:
        self.signum = signum


@dataclass(frozen=True)
class Failure:
    """Why the loop stopped before the scenario's duration, and when [s]."""

    status: Status
    reason: str
    t: float

    @property
    def message(self) -> str:
        return f"{self.reason} at t = {self.t:.3f} s"


@dataclass(frozen=True)
class LoopResult:
    """What one run of the loop produced.

    arrays: the samples taken (trimmed to the steps reached).
    failure: None when the run reached its duration.
    observability: with an estimator: the smallest rank seen, the states unobservable at
        most checked steps, and the fraction of steps each state was unobservable.
    singular_events: the flatness controller's guarded singular steps (None for others).
    loop_wall_s / stage_s: wall time of the loop and of its stages [s].
    compiled: the parts that ran compiled (harness/compiled.py); () on the reference path.
    """

    arrays: RunArrays
    failure: Failure | None
    observability: dict[str, Any] | None
    singular_events: int | None
    loop_wall_s: float
    stage_s: dict[str, float]
    compiled: tuple[str, ...] = ()

    @property
    def status(self) -> Status:
        return "ok" if self.failure is None else self.failure.status

    @property
    def message(self) -> str:
        return "" if self.failure is None else self.failure.message


def failure_of(exc: Exception, t: float) -> Failure:
    """The Failure of a known exception raised by a stage at time t [s]."""
    if isinstance(exc, RiccatiInfeasible):
        return Failure("infeasible", str(exc), t)
    if isinstance(exc, PluginError):
        return Failure("plugin_error", str(exc), t)
    if isinstance(exc, EstimatorError):  # e.g. an H-infinity theta no longer admissible
        return Failure("diverged", f"estimator: {exc}", t)
    return Failure("diverged", f"{type(exc).__name__}: {exc}", t)


# Exceptions that end a run with a status instead of escaping the loop.
RUN_FAILURES = (
    RiccatiInfeasible,
    EstimatorError,
    PluginError,
    FloatingPointError,
    np.linalg.LinAlgError,
)


@dataclass
class _Observability:
    """Running record of the observability rank test (one per estimated step)."""

    n: int
    names: tuple[str, ...]
    rank_min: int = 0
    checks: int = 0
    steps: dict[str, int] = field(default_factory=dict)

    def add(self, missing: tuple[str, ...]) -> None:
        self.rank_min = min(self.rank_min, self.n - len(missing))
        self.checks += 1
        for name in missing:
            self.steps[name] = self.steps.get(name, 0) + 1

    def summary(self) -> dict[str, Any]:
        c = self.checks
        counts = {n: self.steps.get(n, 0) for n in self.names}
        return {
            "rank_min": int(self.rank_min),
            # States unobservable at most of the checked steps (a configuration that cannot
            # see them), and the fraction of steps each state was unobservable.
            "unobservable": [n for n, k in counts.items() if c and k > c / 2],
            "unobservable_fraction": {n: k / c for n, k in counts.items() if c and k},
        }


class _Run:
    """The mutable state of one run of the loop; its methods are the stages."""

    def __init__(self, scn: Scenario, setup: Setup, stop: StopFlag | None) -> None:
        self.scn, self.setup, self.stop = scn, setup, stop
        model, plant = setup.model, setup.plant
        self.dt = 1.0 / scn.controller.rate_hz
        self.n_steps = int(round(scn.duration / self.dt))
        self.ref = TabulatedReference(setup.reference, dt=self.dt, n_steps=self.n_steps)  # type: ignore[arg-type]
        est = setup.estimator
        self.arrays = RunArrays.allocate(
            self.n_steps,
            model.state_names,
            model.input_names,
            with_estimate=est is not None,
            angle_states=model.angle_states,
            n_bodies=len(plant.body_names),
        )
        self.arrays.body_names = plant.body_names
        self.arrays.geoms = plant.geoms
        self._allocate_checks()
        # The prediction the next update starts from (the reset belief, then each predict's).
        self.prior: Belief | None = None
        seeds = np.random.SeedSequence(scn.seed).spawn(3)
        self.rng_sensors = np.random.default_rng(seeds[0])
        self.rng_disturbance = np.random.default_rng(seeds[1])
        self.rng_odometry = np.random.default_rng(seeds[2])
        noise = scn.disturbance.input_noise_std
        self.input_noise = None if noise is None else np.asarray(noise)
        # Rows of the identity for the measured states: the C of the observability check.
        sensors = setup.sensors
        self.C_measured = np.eye(model.n)[sensors.idx if sensors is not None else []]
        self.obs = _Observability(model.n, model.state_names, rank_min=model.n)
        # The compiled twin of the observability test (None: the Python one).
        self.unobservable: Callable[[np.ndarray, np.ndarray], tuple[str, ...]] | None = None
        self.spent = dict.fromkeys(
            ("plant_s", "estimator_s", "observability_s", "controller_s"), 0.0
        )
        self.count = 0
        self.plant_kernel = False  # the fused loop stepped the plant in its whole-step kernel
        # A stop flag is honoured from this step on (a rerun of a refused fused run: `resume`).
        self.stop_from = 0
        self.stop_seen: int | None = None  # the step at which the fused loop saw the flag
        self.u_prev = np.zeros(model.m)
        # A plugin's own per-step diagnostics, one series per name.
        n = self.n_steps + 1
        ctrl = setup.controller
        self.ctrl_diag = (
            DiagnosticSeries("controller", ctrl.name, n)
            if isinstance(ctrl, ControllerPlugin)
            else None
        )
        self.est_diag = (
            DiagnosticSeries("estimator", est.name, n) if isinstance(est, EstimatorPlugin) else None
        )

    def _allocate_checks(self) -> None:
        """Arrays for the consistency check (with an estimator) and the attenuation check
        (with a Riccati controller: one that has a Q), and their static inputs."""
        model, a, ctrl = self.setup.model, self.arrays, self.setup.controller
        Q = getattr(ctrl, "Q", None)
        riccati = isinstance(Q, np.ndarray) and Q.shape == (model.n, model.n)
        estimate = self.setup.estimator is not None and self.setup.sensors is not None
        limits = self.setup.plant.at_limit() is not None
        a.allocate_checks(estimate=estimate, riccati=riccati, limits=limits)
        if riccati:
            L = getattr(ctrl, "L", None)
            a.ctrl_Q = np.array(Q, dtype=np.float64)
            a.ctrl_L = None if L is None else np.array(L, dtype=np.float64)
        if estimate:
            assert self.setup.sensors is not None
            a.meas_std = self.setup.sensors.noise_std_by_state(model.n)

    def timed(self, stage: str, call: Callable[[], Any]) -> Any:
        c0 = time.perf_counter()
        try:
            return call()
        finally:
            self.spent[stage] += time.perf_counter() - c0

    def start(self) -> None:
        """Reset plant, controller and estimator at the reference's start plus initial_error."""
        model, scn = self.setup.model, self.scn
        x_ref0 = np.asarray(self.ref.state(0.0), dtype=np.float64)
        u0 = np.asarray(self.ref.input(0.0), dtype=np.float64)
        x0 = x_ref0.copy()
        for name, off in scn.initial_error.items():
            x0[model.index(name)] += off
        self.setup.plant.reset(x0, u0)
        self.setup.controller.reset(u0)
        if self.setup.estimator is not None:
            P0 = np.eye(model.n) * scn.estimator.initial_std**2
            self.prior = _belief_or_none(self.setup.estimator.reset(x_ref0, P0))
        self.u_prev = u0

    def sample(self, k: int, t: float) -> np.ndarray:
        """Record sample k at t: the true state, the reference, velocity and body poses."""
        plant, a = self.setup.plant, self.arrays
        x = plant.state()
        a.t[k] = t
        a.x[k] = x
        a.x_ref[k] = self.ref.state(t)
        a.u_ref[k] = self.ref.input(t)
        a.vel[k] = plant.planar_velocity()
        poses = plant.body_poses()
        if poses is not None and a.body_pos is not None and a.body_quat is not None:
            a.body_pos[k], a.body_quat[k] = poses
        self.count = k + 1
        return x

    def check(self, k: int, t: float, x: np.ndarray) -> Failure | None:
        """A plant failure, a vehicle far off its path, or a signal ends the run."""
        why = self.setup.plant.failure()
        if why is not None:
            return Failure(why.status, why.reason, t)
        pos_err = np.hypot(*(x[:2] - self.arrays.x_ref[k][:2]))
        if not pos_err < DIVERGED_POSITION_M:
            return Failure("diverged", f"position error {pos_err:.3g} m", t)
        if k >= self.stop_from and self.stop is not None and self.stop.signum is not None:
            return Failure("interrupted", f"stopped by signal {self.stop.signum}", t)
        return None

    def resume(self) -> int:
        """The step from which the stage loop's rerun of this refused fused run honours a
        stop flag: where the fused loop saw it, else the step after the last one it took
        (the signal came during it), so the rerun stops where this run would have; 0 while
        no signal is pending (one that comes during the rerun stops it at once)."""
        if self.stop is None or self.stop.signum is None:
            return 0
        return self.stop_seen if self.stop_seen is not None else self.count

    def estimate(self, k: int, t: float, x: np.ndarray) -> Belief | Failure:
        """The belief the controller acts on: the filter's after this step's measurement, or
        the true state when no estimator runs."""
        est, sensors, a = self.setup.estimator, self.setup.sensors, self.arrays
        if est is None:
            return Belief.exact(x, velocity=a.vel[k])
        assert sensors is not None and a.x_hat is not None and a.vel_hat is not None
        z, idx = sensors.measure(x, k, self.rng_sensors)
        if a.P_hat is not None and a.z_meas is not None:  # what NIS needs: prior, z
            if self.prior is not None:
                a.x_prior[k] = self.prior.x  # type: ignore[index]
                a.P_prior[k] = self.prior.P  # type: ignore[index]
            a.z_meas[k, idx] = z
        belief: Belief = self.timed("estimator_s", lambda: est.update(z, idx))
        a.x_hat[k] = belief.x
        if a.P_hat is not None:
            a.P_hat[k] = belief.P
        if self.est_diag is not None and isinstance(est, EstimatorPlugin):
            self.est_diag.record(k, est.last_diagnostics)
        if belief.velocity is not None:
            a.vel_hat[k] = belief.velocity
        if not np.all(np.isfinite(belief.x)):
            return Failure("diverged", f"the {self.scn.estimator.kind} estimate is not finite", t)
        model, fast_test = self.setup.model, self.unobservable

        def observability() -> tuple[str, ...]:
            if fast_test is not None:
                return fast_test(belief.x, self.u_prev)
            A, _ = model.jacobians(belief.x, self.u_prev)
            return unobservable_states(A, self.C_measured, model.state_names)

        self.obs.add(self.timed("observability_s", observability))
        return belief

    def control(self, k: int, t: float, belief: Belief) -> np.ndarray | Failure:
        """The controller's input at t and its diagnostics (rho used, feasibility, time)."""
        ctrl, a = self.setup.controller, self.arrays
        u = self.timed(
            "controller_s", lambda: np.asarray(ctrl(t, belief, self.ref), dtype=np.float64)
        )
        info = ctrl.info
        if self.ctrl_diag is not None and isinstance(ctrl, ControllerPlugin):
            self.ctrl_diag.record(k, ctrl.last_diagnostics)
        a.rho_used[k] = info.rho_used
        a.solve_us[k] = info.solve_us
        a.feasible[k] = info.feasible
        a.singular[k] = info.singular
        if a.P_ctrl is not None and info.P is not None:  # what the attenuation check needs
            a.P_ctrl[k] = info.P
            a.A_lin[k] = info.A  # type: ignore[index]
            a.B_lin[k] = info.B  # type: ignore[index]
        if not np.all(np.isfinite(u)):
            return Failure("diverged", "controller returned a non-finite input", t)
        a.u[k] = u
        if a.vel_hat is not None and belief.velocity is None:
            # Filters on the paper's state carry no velocity: the one the estimate and
            # the applied input imply (Figs. 7.9 / 7.20 compare it with the truth).
            a.vel_hat[k] = self.setup.model.f(belief.x, u)[:2]
        return u

    def advance(self, k: int, u: np.ndarray) -> None:
        """Hold u (plus input noise) on the plant for one period; then the filter predicts
        with the input its sensors report (odometry) or the commanded one."""
        plant, est, sensors = self.setup.plant, self.setup.estimator, self.setup.sensors
        u_applied = u
        if self.input_noise is not None:
            u_applied = u + self.rng_disturbance.standard_normal(len(u)) * self.input_noise
        self.timed("plant_s", lambda: plant.advance(u_applied, self.dt))
        if self.arrays.at_limit is not None:
            lim = plant.at_limit()
            if lim is not None:
                self.arrays.at_limit[k] = lim
        if est is not None:
            assert sensors is not None
            u_pred = sensors.input_for_prediction(u, plant.measured_input(), k, self.rng_odometry)
            self.prior = _belief_or_none(
                self.timed("estimator_s", lambda: est.predict(u_pred, self.dt))
            )
        self.u_prev = u

    def step(self, k: int) -> Failure | None:
        """One control step k: sample, check, and (before the last sample) act."""
        t = k * self.dt
        x = self.sample(k, t)
        failed = self.check(k, t, x)
        if failed is not None or k == self.n_steps:
            return failed
        belief = self.estimate(k, t, x)
        if isinstance(belief, Failure):
            return belief
        u = self.control(k, t, belief)
        if isinstance(u, Failure):
            return u
        self.advance(k, u)
        return None

    def finish(self) -> RunArrays:
        """The arrays of the steps reached, the last sample's input and estimate filled in."""
        a, count, model, est = self.arrays, self.count, self.setup.model, self.setup.estimator
        # The last sample carries the state only; its input is held from the step before.
        if count and not np.all(np.isfinite(a.u[count - 1])):
            a.u[count - 1] = a.u[count - 2] if count > 1 else a.u_ref[count - 1]
        if est is not None and count and a.x_hat is not None and a.vel_hat is not None:
            try:
                b = est.belief
            except PluginError:  # the run has ended with it already: keep what was recorded
                b = Belief(a.x_hat[count - 1], np.zeros((model.n, model.n)))
            if not np.all(np.isfinite(a.x_hat[count - 1])):
                a.x_hat[count - 1] = b.x
                if b.velocity is not None:
                    a.vel_hat[count - 1] = b.velocity
                elif count > 1:
                    a.vel_hat[count - 1] = model.f(b.x, a.u[count - 1])[:2]
        for series in (self.ctrl_diag, self.est_diag):
            if series is not None:
                a.diagnostics.update(
                    {f"{series.role}.{k}": v for k, v in series.trimmed(count).items()}
                )
        return a.trimmed(count)


def simulate(
    scn: Scenario, setup: Setup, *, stop: StopFlag | None = None, progress: bool = False
) -> LoopResult:
    """Run the loop of one built scenario to its duration or its first failure.

    The built-in parts run as their compiled twins unless the reference path is asked for
    (harness/compiled.py); plugins and parts without a twin run their Python code. Where
    every part has a twin the fused loop runs the steps (harness/fused.py); a run it does
    not decide runs again here, stage by stage, from the start.
    """
    fast = compiled.apply(setup)
    setup = fast.setup
    wall0 = time.perf_counter()
    run: _Run | None = None
    failure: Failure | None = None
    resume = 0
    parts = fast.parts
    if fast.parts and fused.eligible(setup):
        run = _Run(scn, setup, stop)
        bar = _progress_bar(run.n_steps, scn.name or "run") if progress else None
        try:
            run.start()
            failure = fused.run_fused(run, bar)
            parts = (*fast.parts, "loop")
        except fused.Refused:
            resume = run.resume()
            run = None  # the stage loop runs it again from the start
        finally:
            if bar is not None:
                bar.close()
    if run is None:
        run = _Run(scn, setup, stop)
        run.stop_from = resume
        run.unobservable = fast.unobservable
        failure = _stage_loop(run, progress)
    loop_wall = time.perf_counter() - wall0
    if getattr(setup.plant, "compiled", False) is True or run.plant_kernel:
        parts = (*parts, "plant")
    singular = getattr(setup.controller, "singular_events", None)
    return LoopResult(
        arrays=run.finish(),
        failure=failure,
        observability=run.obs.summary() if setup.estimator is not None else None,
        singular_events=int(singular()) if callable(singular) else None,
        loop_wall_s=loop_wall,
        stage_s=run.spent,
        compiled=parts,
    )


def _stage_loop(run: _Run, progress: bool) -> Failure | None:
    """The stages of every control step of `run`, to its duration or first failure."""
    bar = _progress_bar(run.n_steps, run.scn.name or "run") if progress else None
    failure: Failure | None = None
    try:
        run.start()  # a plugin's reset may raise: a failure at t = 0
        for k in range(run.n_steps + 1):
            failure = run.step(k)
            if failure is not None:
                break
            if bar is not None and k < run.n_steps:
                bar.update(1)
    except RUN_FAILURES as exc:
        failure = failure_of(exc, float(run.arrays.t[run.count - 1]) if run.count else 0.0)
    finally:
        if bar is not None:
            bar.close()
    return failure


def _belief_or_none(b: object) -> Belief | None:
    """b when an estimator returned a Belief (the contract), else None (no NIS then)."""
    return b if isinstance(b, Belief) else None


def _progress_bar(total: int, desc: str) -> Any:
    from tqdm import tqdm

    tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked
    return tqdm(total=total, unit="step", desc=desc, leave=False)
