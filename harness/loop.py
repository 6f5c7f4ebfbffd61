"""The loop: plant -> sensors -> estimator -> controller -> plant, at the control rate.

`simulate` runs one built scenario and returns a frozen `LoopResult`. Each control step is
the five stages of harness/pipeline/stages.py, written once as kernels:

    sample    record the true state and the plant's poses at t_k
    check     end the run if the plant failed or the vehicle left the path
    estimate  measure, update the filter, check observability (or hand on the truth)
    control   the controller's input, with its per-step diagnostics
    advance   hold the input (plus input noise) on the plant for one period, then predict

When every stage is built in, a block of steps (BLOCK_S of simulated time) is one call of
`step.control_steps` (compiled, or run as written on the interpreted backend). When the
controller or the estimator is a Python plugin, the same stage kernels run one by one
around it (`_Stages`). A stage that ends the run returns a code; `failure_of_step` turns
it into a typed `Failure` (status, reason, time) at the step where it happened. A
plugin's exception of a known kind is turned into one by `failure_of`. No decision
depends on the wording of a message.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from unimoto.controllers.base import StepInfo
from unimoto.harness import perturbations
from unimoto.harness.build import Setup
from unimoto.harness.output.arrays import RunArrays
from unimoto.harness.pipeline import codes, records, stages
from unimoto.harness.pipeline.log import log_of
from unimoto.harness.pipeline.step import STEP
from unimoto.harness.plants.forces import Forces
from unimoto.harness.plugins import ControllerPlugin, DiagnosticSeries, EstimatorPlugin, PluginError
from unimoto.harness.references.table import TabulatedReference
from unimoto.harness.scenario import Scenario
from unimoto.models.base import FloatArray
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError, RiccatiInfeasible
from unimoto.models.kernel import DEFAULT_BACKEND, Backend, BackendChoice, entry

# Position error [m] beyond which a run is called diverged.
DIVERGED_POSITION_M = 100.0
# Simulated seconds of control steps per call of the compiled step: the records cross from
# Python once a block (harness/pipeline/step.py), and a signal or the progress bar is seen
# between blocks (a block of 0.5 s takes about 10 ms compiled, 40 ms interpreted).
BLOCK_S = 0.5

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
    backend: "compiled" or "interpreted" (models/kernel.py); fused: whether every stage
        was built in (one call a step) or a plugin ran between the stages.
    """

    arrays: RunArrays
    failure: Failure | None
    observability: dict[str, Any] | None
    singular_events: int | None
    loop_wall_s: float
    stage_s: dict[str, float]
    backend: Backend = DEFAULT_BACKEND
    fused: bool = True

    @property
    def status(self) -> Status:
        return "ok" if self.failure is None else self.failure.status

    @property
    def message(self) -> str:
        return "" if self.failure is None else self.failure.message


def failure_of(exc: Exception, t: float) -> Failure:
    """The Failure of a known exception raised by a plugin's stage at time t [s]."""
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


def observability_summary(names: tuple[str, ...], counts: np.ndarray) -> dict[str, Any]:
    """The observability record of a run: counts (n + 2,) the steps each state was
    unobservable, the smallest rank seen, the steps tested."""
    n = len(names)
    checks = int(counts[n + 1])
    steps = {nm: int(counts[i]) for i, nm in enumerate(names)}
    return {
        "rank_min": int(counts[n]),
        # States unobservable at most of the checked steps (a configuration that cannot
        # see them), and the fraction of steps each state was unobservable.
        "unobservable": [nm for nm, c in steps.items() if checks and c > checks / 2],
        "unobservable_fraction": {nm: c / checks for nm, c in steps.items() if checks and c},
    }


class _Loop:
    """One run: its records, arrays and the Python side of its steps."""

    def __init__(self, scn: Scenario, setup: Setup, backend: Backend, stop: StopFlag | None):
        self.scn, self.setup, self.backend, self.stop = scn, setup, backend, stop
        model, plant = setup.model, setup.plant
        self.dt = 1.0 / scn.controller.rate_hz
        self.block_steps = max(1, int(BLOCK_S / self.dt))  # steps per call (fused_steps)
        self.n_steps = int(round(scn.duration / self.dt))
        self.ref = TabulatedReference(setup.reference, dt=self.dt, n_steps=self.n_steps)  # type: ignore[arg-type]
        est, ctrl = setup.estimator, setup.controller
        self.arrays = a = RunArrays.allocate(
            self.n_steps,
            model.state_names,
            model.input_names,
            with_estimate=est is not None,
            angle_states=model.angle_states,
            n_bodies=len(plant.body_names),
        )
        a.body_names = plant.body_names
        a.geoms = plant.geoms
        riccati = records.is_riccati(ctrl, model.n)
        estimate = est is not None and setup.sensors is not None
        a.allocate_checks(estimate=estimate, riccati=riccati, limits=plant.at_limit() is not None)
        if riccati:
            L = getattr(ctrl, "L", None)
            a.ctrl_Q = np.array(ctrl.Q, dtype=np.float64)  # type: ignore[attr-defined]
            a.ctrl_L = None if L is None else np.array(L, dtype=np.float64)
        if estimate:
            assert setup.sensors is not None
            a.meas_std = setup.sensors.noise_std_by_state(model.n)
        t = np.arange(self.n_steps + 1, dtype=np.float64) * self.dt
        a.x_ref[:], a.u_ref[:] = self.ref.rows(t)
        lead = records.feedforward_lead(ctrl)
        u_ff = a.u_ref if lead == 0.0 else self.ref.rows(t + lead)[1]
        if perturbations.has_actuator_faults(scn):
            a.u_applied = np.full((self.n_steps + 1, model.m), np.nan)
        self.log = log_of(a, u_ff, records.flat_rows(ctrl, self.ref, t))
        perts = scn.disturbance.perturbations
        seeds = perturbations.streams(scn.seed, len(perts))
        self.sensors = records.sensors_record(
            setup.sensors, self.n_steps, np.random.default_rng(seeds[0]),
            np.random.default_rng(seeds[2]), model.n,
        )  # fmt: skip
        if perts and setup.sensors is not None:
            self.sensors = perturbations.sensor_faults(
                self.sensors, scn, seeds[perturbations.BASE_STREAMS :],
                n=model.n, n_steps=self.n_steps, dt=self.dt,
            )  # fmt: skip
        self.forces: Forces | None = None
        if hasattr(getattr(plant, "record", None), "forces"):
            per_period = int(round(self.dt / scn.plant.timestep))
            if perturbations.has_forces(scn):
                a.d_wrench = np.zeros((self.n_steps + 1, 6))
            self.forces = perturbations.forces_record(
                perts, seeds[perturbations.BASE_STREAMS :],
                xfrc=plant.record.forces.xfrc, body_names=plant.body_names,  # type: ignore[attr-defined]
                timestep=scn.plant.timestep, per_period=per_period, n_steps=self.n_steps,
                applied=a.d_wrench if a.d_wrench is not None else np.zeros((0, 6)),
            )  # fmt: skip
        noise = scn.disturbance.input_noise_std
        u_noise = np.zeros((self.n_steps, model.m))
        if noise is not None:
            rng = np.random.default_rng(seeds[1])
            u_noise = rng.standard_normal((self.n_steps, model.m)) * np.asarray(noise)
        C = np.eye(model.n)[setup.sensors.idx if setup.sensors is not None else []]
        act_lag, act_gain, act_stuck = perturbations.actuator_faults(
            scn, input_names=model.input_names, n_steps=self.n_steps, dt=self.dt
        )
        self.run = stages.Run(
            code=model.code,
            prm=model.prm,
            dt=self.dt,
            bound=DIVERGED_POSITION_M,
            C_obs=np.ascontiguousarray(C),
            obs_counts=np.zeros(model.n + 2, dtype=np.int64),
            u_prev=np.zeros(model.m),
            u_noise=u_noise,
            noisy=noise is not None,
            spent=np.zeros(4),
            ts=np.zeros(2, dtype=np.int64),
            act_lag=act_lag,
            act_gain=act_gain,
            act_stuck=act_stuck,
            act_u=np.zeros(model.m),
        )
        self.run.obs_counts[model.n] = model.n
        self.count = 0
        # A plugin's own per-step diagnostics, one series per name.
        N = self.n_steps + 1
        self.ctrl_diag = (
            DiagnosticSeries("controller", ctrl.name, N)
            if isinstance(ctrl, ControllerPlugin)
            else None
        )
        self.est_diag = (
            DiagnosticSeries("estimator", est.name, N) if isinstance(est, EstimatorPlugin) else None
        )
        self.filt: Any = None
        self.ctrl: Any = None

    # -- start and finish

    def start(self) -> None:
        """Reset plant, controller and estimator at the reference's start plus initial_error."""
        model, scn, setup = self.setup.model, self.scn, self.setup
        x_ref0 = np.array(self.arrays.x_ref[0], dtype=np.float64)
        u0 = np.array(self.arrays.u_ref[0], dtype=np.float64)
        x0 = x_ref0.copy()
        for name, off in scn.initial_error.items():
            x0[model.index(name)] += off
        for part in (setup.plant, setup.controller, setup.estimator):
            if part is not None and hasattr(part, "backend") and records.is_built_in(part):
                part.backend = self.backend  # type: ignore[union-attr]
        setup.plant.reset(x0, u0)
        if self.forces is not None:  # this run's pushes (none: the plant's xfrc untouched)
            plant: Any = setup.plant
            plant.record = plant.record._replace(forces=self.forces)
        setup.controller.reset(u0)
        if setup.estimator is not None:
            P0 = np.eye(model.n) * scn.estimator.initial_std**2
            setup.estimator.reset(x_ref0, P0)
        self.run.u_prev[:] = u0
        self.run.act_u[:] = u0  # what a stuck actuator holds before its first step
        self.filt = records.filter_record(setup.estimator)
        self.ctrl = records.controller_record(setup.controller, model)
        if setup.estimator is not None and self.filt is None:  # a plugin's: NIS's first prior
            b = setup.estimator.belief
            self._reset_belief = b if isinstance(b, Belief) else None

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

    # -- the steps

    def failure_of_step(self, k: int, code: int, f1: float, f2: float) -> Failure:
        """The Failure of a stage's code at step k (harness/pipeline/codes.py)."""
        t = k * self.dt
        if code == codes.PLANT:
            describe = getattr(self.setup.plant, "describe_failure", None)
            from unimoto.harness.plants.failures import plant_failure

            why = (describe or plant_failure)(int(f1), f2)
            assert why is not None
            return Failure(why.status, why.reason, t)
        if code == codes.DIVERGED:
            return Failure("diverged", f"position error {f1:.3g} m", t)
        if code == codes.ESTIMATE_NOT_FINITE:
            return Failure("diverged", f"the {self.scn.estimator.kind} estimate is not finite", t)
        if code == codes.INPUT_NOT_FINITE:
            return Failure("diverged", "controller returned a non-finite input", t)
        if code == codes.CONTROLLER:
            exc = records.controller_error(self.setup.controller, t, self._belief(k), self.ref)
            return failure_of(exc, t)
        if code == codes.FILTER:
            idx = self.sensors.idx
            return failure_of(records.filter_error(self.setup.estimator, f1, idx), t)
        raise ValueError(f"unknown stage code {code}")

    def step_args(self, k: int = 0) -> tuple[Any, ...]:
        """The arguments of `control_steps` for step k alone, as the last sample."""
        p = self.setup.plant.record  # type: ignore[attr-defined]
        return (k, k + 1, k, p, self.sensors, self.filt, self.ctrl, self.log, self.run)

    def _belief(self, k: int) -> Belief:
        """The belief the controller acted on at step k."""
        a = self.arrays
        if a.x_hat is not None and self.setup.estimator is not None:
            return self.setup.estimator.belief
        return Belief.exact(a.x[k].copy(), velocity=a.vel[k].copy())

    def fused_steps(self, bar: Any) -> Failure | None:
        """The steps in blocks (`block_steps`), each one call of `control_steps` (compiled:
        its overload's entry point, the arguments' types being the same at every call). A
        signal is seen between blocks: the next step is then the last sample."""
        steps = STEP.caller(self.backend, *self.step_args())
        p = self.setup.plant.record  # type: ignore[attr-defined]
        s, f, c, log, run = self.sensors, self.filt, self.ctrl, self.log, self.run
        stop, n, k = self.stop, self.n_steps, 0
        while True:
            stop_now = stop is not None and stop.signum is not None
            last = k if stop_now else n
            k1 = min(k + self.block_steps, last + 1)
            j, code, f1, f2 = steps(k, k1, last, p, s, f, c, log, run)
            self.count = j + 1
            if bar is not None:  # the steps done: those before j, and j if it went on
                bar.update(j + (code == codes.GO) - k)
            if code == codes.SAMPLED:
                if stop_now:
                    assert stop is not None
                    return Failure("interrupted", f"stopped by signal {stop.signum}", j * self.dt)
                return None
            if code != codes.GO:
                return self.failure_of_step(j, code, f1, f2)
            k = k1

    def staged_steps(self, bar: Any) -> Failure | None:
        """Every step stage by stage, a plugin's Python between the stage kernels."""
        stage = self.stages()
        for k in range(self.n_steps + 1):
            belief = self.sense(k, stage)
            if not isinstance(belief, Belief):
                return belief  # a failure, or None after the last sample
            failed = self.act(k, belief, stage)
            if failed is not None:
                return failed
            if bar is not None:
                bar.update(1)
        return None

    def stages(self) -> _Stages:
        """The stage kernels on this run's backend."""
        return _Stages(self.backend)

    def sense(self, k: int, stage: _Stages) -> Belief | Failure | None:
        """The first half of step k: sample, check, and (before the last sample) estimate.

        Returns the belief the input of step k acts on (the filter's after this step's
        measurement, or the true state without an estimator); a Failure when the step ends
        the run; None after the last sample (the run reached its duration)."""
        run_, log, a = self.run, self.log, self.arrays
        p = self.setup.plant.record  # type: ignore[attr-defined]
        est, f, stop = self.setup.estimator, self.filt, self.stop
        t = k * self.dt
        stage.sample(k, p, log, t)
        self.count = k + 1
        code, f1, f2 = stage.check(k, p, log, run_)
        if code != codes.GO:
            return self.failure_of_step(k, code, f1, f2)
        if stop is not None and stop.signum is not None:
            return Failure("interrupted", f"stopped by signal {stop.signum}", t)
        if k == self.n_steps:
            return None
        c0 = time.perf_counter()
        if est is not None and f is None:  # a plugin estimator
            belief = self._plugin_estimate(k, stage)
            if isinstance(belief, Failure):
                return belief
        elif est is not None:
            code, f1, f2 = stage.estimate(k, f, self.sensors, log, run_)
            if code != codes.GO:
                return self.failure_of_step(k, code, f1, f2)
            belief = est.belief
        else:
            belief = Belief.exact(a.x[k].copy(), velocity=a.vel[k].copy())
        run_.spent[stages.ESTIMATOR_S] += time.perf_counter() - c0
        return belief

    def act(
        self, k: int, belief: Belief, stage: _Stages, u: FloatArray | None = None
    ) -> Failure | None:
        """The second half of step k: the input (the controller's from `belief`, or `u`
        given from outside: harness/gym), held on the plant for one period, then the
        filter's prediction. A given u is recorded as a plugin's without diagnostics."""
        run_, log, a = self.run, self.log, self.arrays
        p = self.setup.plant.record  # type: ignore[attr-defined]
        est, f, c, s = self.setup.estimator, self.filt, self.ctrl, self.sensors
        c1 = time.perf_counter()
        if u is not None:
            failed = self._record_input(k, k * self.dt, belief, u, _NO_INFO)
            if failed is not None:
                return failed
        elif c is None:
            failed = self._plugin_control(k, k * self.dt, belief)
            if failed is not None:
                return failed
        else:
            fb = f if f is not None else records.belief_record(belief, a.vel[k])
            code, f1, f2 = stage.control(k, c, fb, log, run_)
            if code != codes.GO:
                return self.failure_of_step(k, code, f1, f2)
        c2 = time.perf_counter()
        run_.spent[stages.CONTROLLER_S] += c2 - c1
        stage.advance(k, p, log, run_)
        c3 = time.perf_counter()
        run_.spent[stages.PLANT_S] += c3 - c2
        if est is not None and f is None:
            u_pred = stage.prediction_input(k, p, s, log.u[k].copy())
            b = est.predict(u_pred, self.dt)
            self.prior = b if isinstance(b, Belief) else None
        elif est is not None:
            code, f1 = stage.predict(k, p, f, s, log, run_)
            if code != codes.GO:
                return self.failure_of_step(k, code, f1, 0.0)
        run_.spent[stages.ESTIMATOR_S] += time.perf_counter() - c3
        return None

    prior: Belief | None = None

    def _plugin_estimate(self, k: int, stage: _Stages) -> Belief | Failure:
        """A plugin estimator's update of step k, recorded as a built-in one's."""
        est, a, log = self.setup.estimator, self.arrays, self.log
        assert est is not None and a.x_hat is not None and a.vel_hat is not None
        z, idx = stage.measure(k, self.sensors, log.x[k])
        if a.P_hat is not None and a.z_meas is not None:  # what NIS needs: prior, z
            prior = self.prior if k else self._reset_belief
            if prior is not None:
                a.x_prior[k] = prior.x  # type: ignore[index]
                a.P_prior[k] = prior.P  # type: ignore[index]
            a.z_meas[k, idx] = z
        belief: Belief = est.update(z, idx)
        a.x_hat[k] = belief.x
        if a.P_hat is not None:
            a.P_hat[k] = belief.P
        if self.est_diag is not None and isinstance(est, EstimatorPlugin):
            self.est_diag.record(k, est.last_diagnostics)
        if belief.velocity is not None:
            a.vel_hat[k] = belief.velocity
        if not np.all(np.isfinite(belief.x)):
            return Failure(
                "diverged", f"the {self.scn.estimator.kind} estimate is not finite", k * self.dt
            )
        c0 = time.perf_counter()
        stage.observe(np.ascontiguousarray(belief.x, dtype=np.float64), self.run)
        self.run.spent[stages.OBSERVABILITY_S] += time.perf_counter() - c0
        return belief

    _reset_belief: Belief | None = None

    def _plugin_control(self, k: int, t: float, belief: Belief) -> Failure | None:
        """A plugin controller's input at step k, with its diagnostics."""
        ctrl = self.setup.controller
        u = np.asarray(ctrl(t, belief, self.ref), dtype=np.float64)
        if self.ctrl_diag is not None and isinstance(ctrl, ControllerPlugin):
            self.ctrl_diag.record(k, ctrl.last_diagnostics)
        return self._record_input(k, t, belief, u, ctrl.info)

    def _record_input(
        self, k: int, t: float, belief: Belief, u: FloatArray, info: StepInfo
    ) -> Failure | None:
        """Record the input u of step k (not from a built-in's kernel) and its step info."""
        a = self.arrays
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
        return None


_NO_INFO = StepInfo()  # the step info of an input given from outside


class _Stages:
    """The stage kernels on a backend, for the steps a plugin takes part in."""

    def __init__(self, backend: Backend) -> None:
        for name, e in _STAGE_ENTRIES.items():
            setattr(self, name, e.run(backend))

    sample: Callable[..., Any]
    check: Callable[..., Any]
    measure: Callable[..., Any]
    estimate: Callable[..., Any]
    observe: Callable[..., Any]
    control: Callable[..., Any]
    advance: Callable[..., Any]
    prediction_input: Callable[..., Any]
    predict: Callable[..., Any]


_STAGE_ENTRIES = {
    name: entry(getattr(stages, name))
    for name in (
        "sample", "check", "measure", "estimate", "observe", "control", "advance",
        "prediction_input", "predict",
    )
}  # fmt: skip


def simulate(
    scn: Scenario,
    setup: Setup,
    *,
    backend: BackendChoice = DEFAULT_BACKEND,
    stop: StopFlag | None = None,
    progress: bool = False,
    on_cold: Callable[[Scenario], None] | None = None,
) -> LoopResult:
    """Run the loop of one built scenario to its duration or its first failure.

    backend: "compiled" or "interpreted" (the same kernels, models/kernel.py); "auto":
    compiled when the compiled step of this run's records is in the disk cache, else
    interpreted (the same figures), calling on_cold(scn) (which may start filling the cache
    in another process). A run with a plugin between the stages takes the interpreted
    backend under "auto".
    """
    wall0 = time.perf_counter()
    fused = records.all_built_in(setup)
    chosen: Backend = "interpreted" if backend == "auto" else backend
    loop = _Loop(scn, setup, chosen, stop)
    bar = None
    failure: Failure | None = None
    try:
        loop.start()  # a plugin's reset may raise: a failure at t = 0
        if backend == "auto" and fused:
            if STEP.load(*loop.step_args()):
                loop.backend = "compiled"
            elif on_cold is not None:
                on_cold(scn)
        elif loop.backend == "compiled" and fused:
            STEP.compile(*loop.step_args())  # before the progress bar and the loop's clock
        wall0 = time.perf_counter()
        bar = _progress_bar(loop.n_steps, scn.name or "run") if progress else None
        failure = loop.fused_steps(bar) if fused else loop.staged_steps(bar)
    except RUN_FAILURES as exc:
        t = float(loop.arrays.t[loop.count - 1]) if loop.count else 0.0
        failure = failure_of(exc, t)
    finally:
        if bar is not None:
            bar.close()
    loop_wall = time.perf_counter() - wall0
    est = setup.estimator
    obs = None
    if est is not None:
        obs = observability_summary(setup.model.state_names, loop.run.obs_counts)
    spent = loop.run.spent
    arrays = loop.finish()
    return LoopResult(
        arrays=arrays,
        failure=failure,
        observability=obs,
        singular_events=records.singular_events(setup.controller, arrays),
        loop_wall_s=loop_wall,
        stage_s={
            "plant_s": float(spent[stages.PLANT_S]),
            "estimator_s": float(spent[stages.ESTIMATOR_S]),
            "observability_s": float(spent[stages.OBSERVABILITY_S]),
            "controller_s": float(spent[stages.CONTROLLER_S]),
        },
        backend=loop.backend,
        fused=fused,
    )


def _progress_bar(total: int, desc: str) -> Any:
    from tqdm import tqdm

    tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked
    return tqdm(total=total, unit="step", desc=desc, leave=False)
