"""`UnimotoEnv`: one scenario as a Gymnasium environment.

The environment is the scenario's run with the action in the place of the controller's
output: the true plant, the reference, the perturbations, the sensors with their noise
and rates, and (unless `estimator=False`) the scenario's estimator in the loop. It runs
the pipeline's own stages (harness/pipeline/): `reset` is `_Loop.start` and the first
half of step 0; `step(u)` records u as step k's input and makes two calls of
harness/gym/kernels.py, `given_input` (advance the plant one control period, the
filter's prediction: `actuate`) and `observed` (sample, check and estimate step k + 1:
`sense`, with the observation's channels, the tracking error and the eq. 7.15 cost),
each one compiled call on the compiled backend. With a plugin estimator the loop's
stage methods run around it instead (`_Loop.act`, `_Loop.sense`). `unimoto.run` with a
controller object runs the same stages, so a policy gives the same trajectory both ways.

Spaces: harness/gym/spaces.py. Reward: harness/gym/reward.py (eq. 7.15), or a callable.
Endings: `terminated` when the step's status is fell, diverged, infeasible or
plugin_error; `truncated` at the scenario's duration (the step that takes the last
sample). info: "status" (ok or the ending's), "message" (the failure's one line, "" while
ok), "t" (simulated time [s]), "u_ref" (the reference's feedforward input at t, the u* of
the reward), "clipped" (whether the action was clipped into the bounds) and, from reset,
"seed". Wall-clock timing is not in info (it would make two equal episodes differ):
`stage_seconds` holds it.

Seeding: `reset(seed=s)` runs the scenario with `seed: s` (the same noise streams; the
initial error is the scenario's, so the same too). `reset()` without a seed runs the
scenario's own seed first, then seeds drawn from the environment's generator.

Actions outside the bounds are clipped (info["clipped"] True) with `on_bounds="clip"`
(the default), refused with ActionError under `on_bounds="raise"`; an action of the wrong
shape or not finite is always refused.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

from unimoto.harness.build import Setup, build
from unimoto.harness.gym.kernels import GIVEN, OBSERVATION, OBSERVED
from unimoto.harness.gym.reward import Eq715Reward, Transition
from unimoto.harness.gym.spaces import (
    OBSERVATION_MODES,
    ObservationMode,
    action_space,
    observation_space,
)
from unimoto.harness.loop import (
    RUN_FAILURES,
    Failure,
    LoopResult,
    _Loop,
    _Stages,
    failure_of,
    observability_summary,
)
from unimoto.harness.output.l2_gain import error_weights
from unimoto.harness.pipeline import codes, records, stages
from unimoto.harness.plants.cache import PlantCache
from unimoto.harness.scenario import Scenario, load_named, one_line, validate_overridden
from unimoto.models.base import FloatArray
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError, ScenarioError, UnimotoError
from unimoto.models.kernel import Backend

_SENSED = True  # `_sense`'s belief on the kernel path (the filter's is in its record)

# Statuses that end an episode as `terminated` (the MDP's own end, not the time limit).
TERMINAL = ("fell", "diverged", "infeasible", "plugin_error")


def _within(v: float, lo: float, hi: float) -> bool:
    return lo <= v <= hi


class ActionError(UnimotoError, ValueError):
    """An action the environment refuses (shape, not finite, outside the bounds)."""


class ExternalAction:
    """The controller of an environment's run: its inputs come from `step(action)`."""

    def reset(self, u0: FloatArray) -> None:
        pass

    def __call__(self, t: float, belief: Belief, ref: object) -> FloatArray:
        raise RuntimeError("an environment's inputs are its actions")


class UnimotoEnv(gymnasium.Env[FloatArray, FloatArray]):
    """A scenario as an environment (module text).

    scenario: a Scenario, a scenario file's path or a shipped scenario's name;
    overrides: "dotted.key=value" strings (`--set`); observation: "measured" (default),
    "estimate" or "state" (spaces.py); estimator: False leaves the scenario's estimator out
    (its sensors and their noise stay); reward: a callable of a `Transition` (default the
    eq. 7.15 reward); on_bounds: "clip" or "raise"; backend: "compiled", "interpreted" or
    "auto" (the kernels' backend, models/kernel.py; auto: compiled where the disk cache
    holds both of a step's calls for the episode's records, else interpreted; it compiles
    nothing). A subclass's VEHICLE refuses a scenario of another vehicle.
    """

    metadata: dict[str, Any] = {"render_modes": []}
    VEHICLE: str | None = None

    def __init__(
        self,
        scenario: Scenario | str | os.PathLike[str],
        *,
        overrides: Sequence[str] = (),
        observation: str = "measured",
        estimator: bool = True,
        reward: Callable[[Transition], float] | None = None,
        on_bounds: str = "clip",
        backend: str = "auto",
    ) -> None:
        self.scenario = _resolve(scenario, overrides)
        where = self.scenario.name or "scenario"
        if self.VEHICLE is not None and self.scenario.vehicle != self.VEHICLE:
            raise ScenarioError(
                f"{where}: a {self.scenario.vehicle} scenario, this environment drives the "
                f"{self.VEHICLE}"
            )
        if observation not in OBSERVATION_MODES:
            raise ScenarioError(
                f"observation: {observation!r} is not offered (measured, estimate or state)"
            )
        if on_bounds not in ("clip", "raise"):
            raise ScenarioError(f"on_bounds: must be clip or raise, got {on_bounds!r}")
        if backend not in ("auto", "compiled", "interpreted"):
            raise ScenarioError(f"backend: must be auto, compiled or interpreted, got {backend!r}")
        if reward is not None and not callable(reward):
            raise ScenarioError(f"reward: expected a callable of a Transition, got {reward!r}")
        self.backend: Backend = "compiled" if backend == "compiled" else "interpreted"
        self._auto = backend == "auto"
        self.mode: ObservationMode = observation  # type: ignore[assignment]
        self.use_estimator = bool(estimator)
        self.on_bounds = on_bounds
        self._plants = PlantCache()
        setup = self._build(self.scenario)
        model = setup.model
        k = 0 if setup.sensors is None else len(setup.sensors.state.idx)
        if self.mode == "measured" and k == 0:
            raise ScenarioError(
                f"{where}: observation 'measured' needs sensors (estimator.measure); offered: state"
            )
        if self.mode == "estimate" and setup.estimator is None:
            raise ScenarioError(
                f"{where}: observation 'estimate' needs an estimator in the loop; "
                f"offered: {'measured, ' if k else ''}state"
            )
        q, r = error_weights(self.scenario.controller, self.scenario.vehicle)
        self.reward_fn: Callable[[Transition], float] = reward or Eq715Reward(q, r)
        self.model = model
        self.box = action_space(setup.plant, model.m)
        self._lo, self._hi = self.box.low.tolist(), self.box.high.tolist()
        self._bounded = not all(map(math.isinf, self._lo + self._hi))
        self.action_space = self.box  # type: ignore[assignment]
        self.observation_space = observation_space(self.mode, model.n, k)  # type: ignore[assignment]
        self._setup = setup
        self._loop: _Loop | None = None
        self._stage: _Stages | None = None
        self._first = True
        self._k = 0
        self._belief: Belief | None = None
        self._ended: Failure | None = None
        self._done = False
        self._measured = np.zeros(2 * k)  # the measured observation: z, then the flags
        self._z, self._fresh = self._measured[:k], self._measured[k:]
        self._state = np.zeros(3 * model.n)  # the state observation: x, x_ref, e
        self._e = self._state[2 * model.n :]
        self._fast: tuple[Callable[..., Any], Callable[..., Any]] | None = None
        self._args: tuple[Any, ...] = ()
        self._eq715 = self.reward_fn if isinstance(self.reward_fn, Eq715Reward) else None
        # The kernel's outputs (observation channels, flags, state) and the eq. 7.15 weights.
        w = (q, r) if self._eq715 is None else (self._eq715.q, self._eq715.r)
        q_w = np.ascontiguousarray(w[0], dtype=np.float64)
        self._out = (self._z, self._fresh, self._state, q_w, float(w[1]))
        self._cost = 0.0
        self._wall0 = 0.0

    # -- building

    def _build(self, scn: Scenario) -> Setup:
        """The run's parts, as `unimoto.run` builds them for a controller object."""
        from unimoto.harness.run import _check_start, _substitute

        where = scn.name or "scenario"
        try:
            setup = build(scn, self._plants, source=where)
            _check_start(scn, setup)
        except (ValueError, EstimatorError) as exc:
            raise ScenarioError(one_line(f"{where}: {exc}")) from None
        _substitute(setup, ExternalAction(), None, where=where)
        if not self.use_estimator:
            setup.estimator = None
        return setup

    # -- the Gymnasium API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[FloatArray, dict[str, Any]]:
        first, self._first = self._first, False
        super().reset(seed=seed)
        if seed is not None:
            s = int(seed)
        elif first:
            s = self.scenario.seed
        else:
            s = int(self.np_random.integers(0, 2**31 - 1))
        scn = self.scenario.model_copy(update={"seed": s})
        setup = self._build(scn) if self._loop is not None else self._setup
        self._setup = setup
        self._loop = loop = _Loop(scn, setup, self.backend, None)
        self._stage = loop.stages()
        self._k, self._ended, self._done = 0, None, False
        self._measured[:] = 0.0
        self._wall0 = time.perf_counter()
        try:
            loop.start()
            self._fast = self._kernels(loop)
            sensed = self._sense(0)
        except RUN_FAILURES as exc:
            sensed = failure_of(exc, 0.0)
        if isinstance(sensed, Failure):
            self._ended = sensed
        return self._observation(), {**self._info(False), "seed": s}

    def step(self, action: FloatArray) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        loop, stage = self._loop, self._stage
        if loop is None or stage is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if self._done:
            raise gymnasium.error.ResetNeeded("the episode has ended: call reset()")
        u, clipped = self._action(action)
        k = self._k
        if self._ended is not None:  # failed at reset: nothing to act on
            self._done = True
            return self._observation(), 0.0, True, False, self._info(clipped)
        reward = 0.0
        try:
            sensed: object = self._act(k, u)
            if sensed is None:
                self._k = k + 1
                sensed = self._sense(k + 1)
        except RUN_FAILURES as exc:
            sensed = failure_of(exc, loop.count and float(loop.arrays.t[loop.count - 1]))
        if loop.count == k + 2:  # the state the input led to was sampled
            if self._eq715 is not None:  # the observation kernel's cost
                reward = -0.5 * loop.dt * self._cost
            else:
                reward = float(self.reward_fn(self._transition(k, u)))
        terminated = isinstance(sensed, Failure)
        truncated = sensed is None
        if terminated:
            self._ended = sensed  # type: ignore[assignment]
        self._done = terminated or truncated
        return self._observation(), reward, terminated, truncated, self._info(clipped)

    # -- the parts of a step

    def _kernels(self, loop: _Loop) -> tuple[Callable[..., Any], Callable[..., Any]] | None:
        """The compiled (or interpreted) entries of step.py's `observed` and `given_input`
        for this episode's records; None with a plugin estimator (the loop's stage methods
        run around it)."""
        if self._setup.estimator is not None and loop.filt is None:
            return None
        p, s, f, log, run = self._setup.plant.record, loop.sensors, loop.filt, loop.log, loop.run  # type: ignore[attr-defined]
        observed_args = (0, False, p, s, f, log, run, *self._out)
        given_args = (0, p, s, f, log, run)
        if self._auto and OBSERVED.load(*observed_args) and GIVEN.load(*given_args):
            loop.backend = "compiled"  # both calls are in the disk cache (as a run's auto)
        sense = OBSERVED.caller(loop.backend, *observed_args)
        given = GIVEN.caller(loop.backend, *given_args)
        self._args = (p, s, f, log, run)
        return sense, given

    def _sense(self, k: int) -> object:
        """The first half of step k (`_Loop.sense`), and the observation's channels and
        tracking error; a Failure, None after the last sample, else the belief (kernel
        path: True in its place)."""
        loop = self._loop
        assert loop is not None
        if self._fast is not None:
            p, s, f, log, run = self._args
            code, f1, f2, self._cost = self._fast[0](
                k, k == loop.n_steps, p, s, f, log, run, *self._out
            )
            loop.count = k + 1
            if code == codes.GO:
                return _SENSED
            if code == codes.SAMPLED:
                return None
            return loop.failure_of_step(k, code, f1, f2)
        stage = self._stage
        assert stage is not None
        sensed = loop.sense(k, stage)
        if isinstance(sensed, Belief):
            self._belief = sensed
        self._cost = OBSERVATION.run(self.backend)(
            k, isinstance(sensed, Belief), loop.sensors, loop.log, loop.run, *self._out
        )
        return sensed

    def _act(self, k: int, u: FloatArray) -> Failure | None:
        """The second half of step k with the input u (`_Loop.act`)."""
        loop = self._loop
        assert loop is not None
        if self._fast is None:
            assert self._stage is not None and self._belief is not None
            return loop.act(k, self._belief, self._stage, u)
        loop.arrays.u[k] = u
        code, f1, f2 = self._fast[1](k, *self._args)
        return None if code == codes.GO else loop.failure_of_step(k, code, f1, f2)

    def _action(self, action: FloatArray) -> tuple[FloatArray, bool]:
        """The action as the input of the step: checked, clipped or refused."""
        m = self.model.m
        if type(action) is np.ndarray and action.dtype == np.float64 and action.shape == (m,):
            u = action.copy()  # the usual action: no conversion
        else:
            try:
                u = np.array(action, dtype=np.float64).reshape(-1)
            except (TypeError, ValueError):
                raise ActionError(f"action: expected {m} numbers, got {action!r}") from None
            if u.shape != (m,) or np.ndim(action) > 1:
                raise ActionError(f"action: expected shape ({m},), got {np.shape(action)}")
        vals = u.tolist()
        if not all(map(math.isfinite, vals)):
            raise ActionError(f"action: not finite: {vals}")
        if not self._bounded or all(map(_within, vals, self._lo, self._hi)):
            return u, False
        if self.on_bounds == "raise":
            names = self.model.input_names
            j = next(j for j, v in enumerate(vals) if not _within(v, self._lo[j], self._hi[j]))
            raise ActionError(
                f"action: {names[j]} = {vals[j]:g} outside [{self._lo[j]:g}, {self._hi[j]:g}] "
                "(on_bounds: raise)"
            )
        return np.clip(u, self.box.low, self.box.high), True

    def _transition(self, k: int, u: FloatArray) -> Transition:
        loop = self._loop
        assert loop is not None
        a = loop.arrays
        x, x_ref = a.x[k + 1].copy(), a.x_ref[k + 1].copy()
        return Transition(
            t=float(a.t[k + 1]),
            x=x,
            x_ref=x_ref,
            e=self._e.copy(),
            u=u,
            u_ref=a.u_ref[k].copy(),
            dt=loop.dt,
        )

    def _observation(self) -> FloatArray:
        loop = self._loop
        assert loop is not None
        i = max(loop.count - 1, 0)
        a = loop.arrays
        if self.mode == "measured":
            return self._measured.copy()
        if self.mode == "estimate":
            assert a.x_hat is not None
            if self._ended is not None or i != self._k:  # failed: the last estimate recorded
                return a.x_hat[max(i - 1, 0)].copy()
            if i < loop.n_steps:
                return a.x_hat[i].copy()
            return np.array(self._setup.estimator.belief.x, dtype=np.float64)  # type: ignore[union-attr]
        return self._state.copy()

    def _info(self, clipped: bool) -> dict[str, Any]:
        loop = self._loop
        assert loop is not None
        f = self._ended
        i = max(loop.count - 1, 0)
        return {
            "status": "ok" if f is None else f.status,
            "message": "" if f is None else f.message,
            "t": float(loop.arrays.t[i]),
            "u_ref": np.array(loop.arrays.u_ref[i]),
            "clipped": clipped,
        }

    # -- what the episode was

    @property
    def reference(self) -> object:
        """The episode's reference (`state(t)`, `input(t)`, `flat(t)`: models/base.py)."""
        assert self._loop is not None, "call reset() first"
        return self._loop.ref

    @property
    def stage_seconds(self) -> dict[str, float]:
        """Wall time of the episode's stages so far [s]."""
        assert self._loop is not None, "call reset() first"
        spent = self._loop.run.spent
        return {
            "plant_s": float(spent[stages.PLANT_S]),
            "estimator_s": float(spent[stages.ESTIMATOR_S]),
            "observability_s": float(spent[stages.OBSERVABILITY_S]),
            "controller_s": float(spent[stages.CONTROLLER_S]),
        }

    def episode(self) -> LoopResult:
        """The episode so far as a loop's result (the arrays trimmed to the samples taken)."""
        loop = self._loop
        assert loop is not None, "call reset() first"
        setup = self._setup
        obs = None
        if setup.estimator is not None:
            obs = observability_summary(setup.model.state_names, loop.run.obs_counts)
        import copy

        kept = loop.arrays  # finish() fills in the last sample: on a copy, the episode goes on
        loop.arrays = copy.deepcopy(kept)
        try:
            arrays = loop.finish()
        finally:
            loop.arrays = kept
        return LoopResult(
            arrays=arrays,
            failure=self._ended,
            observability=obs,
            singular_events=records.singular_events(setup.controller, arrays),
            loop_wall_s=time.perf_counter() - self._wall0,
            stage_s=self.stage_seconds,
            backend=loop.backend,
            fused=False,
        )

    def write(self, out_dir: str | os.PathLike[str] | None = None) -> Any:
        """The episode as a run (harness/run.py's writer): an Outcome with its metrics;
        with out_dir, NAME+gym.json, .npz and .rrd written there as `unimoto run` writes."""
        from unimoto.harness.run import outcome_of

        loop = self._loop
        assert loop is not None, "call reset() first"
        scn = loop.scn.model_copy(update={"name": f"{loop.scn.name or 'run'}+gym"})
        return outcome_of(
            scn,
            self._setup,
            self.episode(),
            None if out_dir is None else Path(out_dir),
            wall0=self._wall0,
        )


class UnicycleEnv(UnimotoEnv):
    """unimoto/Unicycle-v0: a unicycle scenario (default unicycle_hinf_hinfkf)."""

    VEHICLE = "unicycle"

    def __init__(self, scenario: Scenario | str | os.PathLike[str] = "unicycle_hinf_hinfkf",
                 **options: Any) -> None:  # fmt: skip
        super().__init__(scenario, **options)


class MotorcycleEnv(UnimotoEnv):
    """unimoto/Motorcycle-v0: a motorcycle scenario (default motorcycle_lane_change)."""

    VEHICLE = "motorcycle"

    def __init__(self, scenario: Scenario | str | os.PathLike[str] = "motorcycle_lane_change",
                 **options: Any) -> None:  # fmt: skip
        super().__init__(scenario, **options)


def _resolve(scenario: object, overrides: Sequence[str]) -> Scenario:
    """The typed scenario of a Scenario, a file or a shipped name, with overrides."""
    if isinstance(overrides, str):
        overrides = [overrides]
    if not isinstance(overrides, list | tuple) or not all(isinstance(o, str) for o in overrides):
        raise ScenarioError(f"overrides: expected a list of 'key=value' strings, got {overrides!r}")
    if isinstance(scenario, Scenario):
        tree = scenario.model_dump(mode="python")
        return validate_overridden(tree, list(overrides), source=scenario.name or "scenario")
    if isinstance(scenario, str | os.PathLike):
        return load_named(os.fspath(scenario), list(overrides))
    raise ScenarioError(
        f"scenario: expected a Scenario, a scenario file's path or a shipped name, got {scenario!r}"
    )
