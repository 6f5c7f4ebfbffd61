"""The plugin contract: a user's controller or estimator, named by "module:attribute".

A scenario names a factory instead of a built-in kind::

    controller:
      kind: plugin
      factory: mypackage.tracking:make_controller   # importable module : attribute
      params: {k_x: 1.0, k_y: 4.0}                   # free-form, handed to the factory

The harness imports the module (``importlib.import_module``; the module must be
importable in every process that runs the scenario: put its folder on PYTHONPATH or
install it as a package), looks the attribute up, calls it once per run with one
argument, a `ControllerContext` (or an `EstimatorContext`), and checks that what it
returns has the protocol's methods. No registry and no entry-point scan: the dotted
name is the whole mechanism. Every failure up to that point (no module, no attribute,
not callable, the factory raises, the object lacks a method) is a `ScenarioError`
whose one line names the scenario file, the field (``controller.factory``) and what
is wrong: bad input, refused before the run starts.

A controller plugin (`PluginController`) needs ``reset(u0)`` and
``__call__(t, belief, ref) -> u``. It may also have

- ``info``: a `StepInfo` (rho_used, feasible, solve_us, singular) describing the last
  step, for a controller that solves a Riccati equation or has a singularity guard;
  absent, each step records StepInfo() (no Riccati solve, feasible, not singular);
- ``diagnostics``: a mapping of names to floats, read after each step and recorded as
  one time series per name (the metrics JSON lists the names; the .npz and the .rrd
  hold the series). Names are letters, digits and underscores; at most
  `MAX_DIAGNOSTICS`.

An estimator plugin (`PluginEstimator`) needs ``reset(x0, P0)``, ``predict(u, dt)``,
``update(z, idx)`` (each returning a `Belief`) and the ``belief`` property, exactly as
`unimoto.estimators.base.Estimator`; ``diagnostics`` as above.

An exception a plugin raises while the run goes on (in reset, a step, predict, update)
becomes a `PluginError`: the run ends with status ``plugin_error`` at that time and still
writes its three files, whose metrics name the plugin, the method and the exception
(exit code 1, as for any run that did not end ok). The status is not the suite's
``error``, which means a scenario that could not be loaded or built at all.

The metrics record each plugin under ``plugins``: ``{"controller": {"factory":
"pkg.mod:attr", "params": {...}, "diagnostics": [names]}}`` (``"object":
"module.Type"`` in place of the factory for an object passed to `unimoto.run`); the
recording carries the same metrics and the scenario YAML, and the diagnostics as
``/plugins/<controller|estimator>/<name>``.

Plugins in batch runs: `unimoto suite` and `unimoto sweep` import the module in each
worker process (the process pool forks from a parent that has imported it; Ray workers
import it themselves), so the module must be importable there too: PYTHONPATH set in the
environment that starts the command (Ray: the cluster's workers' environment, or
``runtime_env={"env_vars": {"PYTHONPATH": ...}}``), or the module installed as a package.

A plugin sees only what a controller (or an estimator) may know: the paper's model
of the vehicle (not the plant), the control period, its params, and for an estimator
the sensors' channels and noise; never whether the plant is MuJoCo or the model.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

import numpy as np

from unimoto.controllers.base import StepInfo
from unimoto.models.base import FloatArray, Model, Reference
from unimoto.models.belief import Belief
from unimoto.models.errors import ScenarioError, UnimotoError

__all__ = [
    "MAX_DIAGNOSTICS",
    "Belief",
    "ControllerContext",
    "DiagnosticSeries",
    "EstimatorContext",
    "FloatArray",
    "Model",
    "PluginController",
    "PluginError",
    "PluginEstimator",
    "Reference",
    "SensorSpec",
    "StepInfo",
    "build_controller_plugin",
    "build_estimator_plugin",
    "load_factory",
    "wrap_controller",
    "wrap_estimator",
]

# Most diagnostic series one plugin may report (each is one array and one .rrd series).
MAX_DIAGNOSTICS = 32
_DIAG_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")


# ---------------------------------------------------------------------------
# What a factory receives


def _frozen(params: Mapping[str, Any] | None) -> Mapping[str, Any]:
    """A read-only copy: a plugin cannot change the scenario's params (nor another run's)."""
    return MappingProxyType(copy.deepcopy(dict(params or {})))


@dataclass(frozen=True)
class ControllerContext:
    """What a controller factory is given (all a controller may know).

    model: the paper's model of the vehicle (unimoto.models.base.Model): state_names,
      input_names, angle_states, f(x, u), jacobians(x, u), error(x, x_ref).
    dt: the control period [s] (1 / controller.rate_hz); the input is held over it.
    params: the scenario's controller.params, read-only (free-form: the plugin checks them).
    vehicle: "unicycle" | "motorcycle".
    """

    model: Model
    dt: float
    params: Mapping[str, Any] = field(default_factory=lambda: _frozen(None))
    vehicle: str = "unicycle"

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))


@dataclass(frozen=True)
class SensorSpec:
    """What an estimator may know of the sensors.

    measure: the measured channels as the scenario names them (estimator.measure), in order.
    noise_std: (k,) their noise standard deviations, in that order.
    rate_hz: (k,) their sample rates [Hz].
    state_idx: indices of the measured states in the model's state order; `update(z, idx)`
      gets a subset of these (a slow channel is not due at every step).
    state_noise_std: (n,) noise std per state, nan for an unmeasured state.
    input_idx: indices of the measured inputs (the unicycle's odometry v and gyro omega);
      `predict(u, dt)` gets those entries measured in place of the command when due.
    """

    measure: tuple[str, ...]
    noise_std: tuple[float, ...]
    rate_hz: tuple[float, ...]
    state_idx: tuple[int, ...]
    state_noise_std: FloatArray
    input_idx: tuple[int, ...]


@dataclass(frozen=True)
class EstimatorContext:
    """What an estimator factory is given: a controller's context plus the sensors.

    model, dt, params (the scenario's estimator.params), vehicle: as in ControllerContext.
    sensors: the measured channels and their noise (SensorSpec).
    initial_std: estimator.initial_std; the loop calls reset(x0, P0) with
      P0 = initial_std**2 * I and x0 the reference's start.
    """

    model: Model
    dt: float
    sensors: SensorSpec
    params: Mapping[str, Any] = field(default_factory=lambda: _frozen(None))
    vehicle: str = "unicycle"
    initial_std: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen(self.params))


# ---------------------------------------------------------------------------
# What a factory returns


@runtime_checkable
class PluginController(Protocol):
    """A controller plugin: `reset(u0)` before the run, then u = obj(t, belief, ref) each step.

    u0: (m,) the reference's feedforward input at t = 0. belief.x (n,) is the true state
    when no estimator runs, else the estimate; ref.state(t) (n,), ref.input(t) (m,) and
    ref.flat(t) are the reference at any time t (ahead too). u: (m,) the input to hold
    for dt seconds, in the model's input order. Optional: `info` (StepInfo),
    `diagnostics` (Mapping[str, float]).
    """

    def reset(self, u0: FloatArray) -> None: ...

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray: ...


@runtime_checkable
class PluginEstimator(Protocol):
    """An estimator plugin, the protocol of unimoto.estimators.base.Estimator.

    reset(x0 (n,), P0 (n x n)), predict(u (m,), dt), update(z (k,), idx (k,)) each return
    the new Belief; `belief` is the current one. Optional: `diagnostics`.
    """

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief: ...

    def predict(self, u: FloatArray, dt: float) -> Belief: ...

    def update(self, z: FloatArray, idx: FloatArray) -> Belief: ...

    @property
    def belief(self) -> Belief: ...


# The members each protocol requires, checked without calling them (a property such as
# `belief` is looked up statically, so an estimator that is not reset yet passes).
CONTROLLER_METHODS = ("__call__", "reset")
ESTIMATOR_METHODS = ("reset", "predict", "update")
ESTIMATOR_ATTRIBUTES = ("belief",)


class PluginError(UnimotoError):
    """A plugin raised (or returned something unusable) while the run went on.

    role: "controller" | "estimator"; plugin: its name (the factory string, or the type
    of an object passed from Python); method: where it happened ("reset", "__call__",
    "predict", "update", "diagnostics"); what: one line (the exception's type and text).
    """

    def __init__(self, role: str, plugin: str, method: str, what: str) -> None:
        super().__init__(f"{role} plugin {plugin}: {method} {what}")
        self.role = role
        self.plugin = plugin
        self.method = method
        self.what = what


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if len(text) > 200:
        text = text[:197] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def missing_members(
    obj: object, methods: tuple[str, ...], attributes: tuple[str, ...] = ()
) -> list[str]:
    """The protocol members that `obj` lacks (a method must be callable). Nothing is called."""
    missing = []
    for name in methods:
        if name == "__call__":
            if not callable(obj):
                missing.append(name)
            continue
        try:
            member = inspect.getattr_static(obj, name)
        except AttributeError:
            missing.append(name)
            continue
        if not (callable(member) or isinstance(member, staticmethod | classmethod)):
            missing.append(name)
    for name in attributes:
        try:
            inspect.getattr_static(obj, name)
        except AttributeError:
            missing.append(name)
    return missing


# ---------------------------------------------------------------------------
# Loading "module:attribute"


def load_factory(spec: str, *, where: str) -> Callable[..., Any]:
    """The callable that `spec` ("package.module:attribute[.attribute]") names.

    `where` prefixes every error: "<file>: controller.factory". Raises ScenarioError
    (one line) when the module cannot be imported, the attribute is missing, or it is
    not callable.
    """
    module_name, sep, attr_path = spec.partition(":")
    if not sep or not module_name.strip() or not attr_path.strip():
        raise ScenarioError(f"{where}: {spec!r} is not of the form 'module:attribute'")
    module_name, attr_path = module_name.strip(), attr_path.strip()
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name is not None and module_name.startswith(exc.name):
            raise ScenarioError(
                f"{where}: cannot import module {module_name!r} (no module named {exc.name!r}; "
                "is its folder on PYTHONPATH, or the package installed?)"
            ) from None
        raise ScenarioError(
            f"{where}: importing {module_name!r} failed: {_one_line(exc)}"
        ) from None
    except Exception as exc:  # a syntax error or any exception at the module's import
        raise ScenarioError(
            f"{where}: importing {module_name!r} failed: {_one_line(exc)}"
        ) from None
    obj: Any = module
    for part in attr_path.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ScenarioError(
                f"{where}: module {module_name!r} has no attribute {attr_path!r}"
            ) from None
    if not callable(obj):
        raise ScenarioError(
            f"{where}: {spec!r} is not callable (it is a {type(obj).__name__}); "
            "name a function or class that takes the context and returns the plugin"
        )
    return obj  # type: ignore[no-any-return]


def _call_factory(factory: Callable[..., Any], ctx: object, *, spec: str, where: str) -> Any:
    try:
        return factory(ctx)
    except Exception as exc:
        raise ScenarioError(f"{where}: {spec!r} raised {_one_line(exc)}") from None


def _require(obj: object, missing: list[str], *, role: str, spec: str, where: str) -> None:
    if missing:
        raise ScenarioError(
            f"{where}: {spec!r} returned a {type(obj).__name__} without "
            f"{', '.join(missing)} (the {role} protocol of unimoto.harness.plugins)"
        )


# ---------------------------------------------------------------------------
# Diagnostics


def read_diagnostics(raw: object, *, role: str, plugin: str) -> dict[str, float]:
    """A plugin's `diagnostics` as {name: float}; PluginError when it is not one."""
    if raw is None:
        return {}
    if not isinstance(raw, Mapping):
        raise PluginError(role, plugin, "diagnostics", f"is a {type(raw).__name__}, not a mapping")
    out: dict[str, float] = {}
    for key, value in raw.items():
        if not isinstance(key, str) or not _DIAG_NAME.match(key):
            raise PluginError(
                role, plugin, "diagnostics", f"name {key!r} is not letters, digits and _"
            )
        try:
            out[key] = float(value)
        except (TypeError, ValueError):
            raise PluginError(
                role, plugin, "diagnostics", f"[{key!r}] is {value!r}, not a number"
            ) from None
    return out


@dataclass
class DiagnosticSeries:
    """A plugin's per-step diagnostics, one (N,) float64 series per name (nan where absent).

    `record(k, values)` stores step k; the names are those seen so far, at most
    MAX_DIAGNOSTICS.
    """

    role: str
    plugin: str
    n_samples: int
    series: dict[str, FloatArray] = field(default_factory=dict)

    def record(self, k: int, values: Mapping[str, float]) -> None:
        for name, v in values.items():
            arr = self.series.get(name)
            if arr is None:
                if len(self.series) >= MAX_DIAGNOSTICS:
                    raise PluginError(
                        self.role,
                        self.plugin,
                        "diagnostics",
                        f"reports more than {MAX_DIAGNOSTICS} names",
                    )
                arr = self.series[name] = np.full(self.n_samples, np.nan)
            arr[k] = v

    def trimmed(self, count: int) -> dict[str, FloatArray]:
        return {name: arr[:count] for name, arr in self.series.items()}


# ---------------------------------------------------------------------------
# The wrappers the loop drives


class ControllerPlugin:
    """A controller plugin behind the harness's Controller protocol (controllers/base.py).

    Each call is checked: an exception, an input of the wrong shape or diagnostics that
    are not numbers become a PluginError naming the plugin and the method.
    record: what the metrics say of the plugin ({"factory": ..., "params": ...}, or
    {"object": "module.Type"} for an object passed from Python).
    """

    role = "controller"

    def __init__(
        self,
        obj: PluginController,
        *,
        name: str,
        n_inputs: int,
        record: Mapping[str, Any] | None = None,
    ) -> None:
        self.obj = obj
        self.name = name
        self.record: dict[str, Any] = dict(record or {"object": name})
        self._m = n_inputs
        self._has_info = _has(obj, "info")
        self._has_diag = _has(obj, "diagnostics")
        self.info = StepInfo()
        self.last_diagnostics: dict[str, float] = {}

    def _fail(self, method: str, what: str) -> PluginError:
        return PluginError(self.role, self.name, method, what)

    def reset(self, u0: FloatArray) -> None:
        try:
            self.obj.reset(u0)
        except Exception as exc:
            raise self._fail("reset", f"raised {_one_line(exc)}") from exc
        self.info = StepInfo()
        self.last_diagnostics = {}

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        try:
            raw = self.obj(t, belief, ref)
            u = np.asarray(raw, dtype=np.float64)
        except Exception as exc:
            raise self._fail("__call__", f"raised {_one_line(exc)}") from exc
        if u.shape != (self._m,):
            raise self._fail("__call__", f"returned shape {u.shape}, expected ({self._m},)")
        if self._has_info:
            try:
                info = self.obj.info  # type: ignore[attr-defined]
            except Exception as exc:
                raise self._fail("info", f"raised {_one_line(exc)}") from exc
            self.info = _as_step_info(info)
        if self._has_diag:
            try:
                raw_diag = self.obj.diagnostics  # type: ignore[attr-defined]
            except Exception as exc:
                raise self._fail("diagnostics", f"raised {_one_line(exc)}") from exc
            self.last_diagnostics = read_diagnostics(raw_diag, role=self.role, plugin=self.name)
        return u


class EstimatorPlugin:
    """An estimator plugin behind the harness's Estimator protocol (estimators/base.py);
    checked and recorded as ControllerPlugin is."""

    role = "estimator"

    def __init__(
        self,
        obj: PluginEstimator,
        *,
        name: str,
        n_states: int,
        record: Mapping[str, Any] | None = None,
    ) -> None:
        self.obj = obj
        self.name = name
        self.record: dict[str, Any] = dict(record or {"object": name})
        self._n = n_states
        self._has_diag = _has(obj, "diagnostics")
        self.last_diagnostics: dict[str, float] = {}

    def _checked(self, method: str, call: Callable[[], object]) -> Belief:
        try:
            b = call()
        except Exception as exc:
            raise PluginError(self.role, self.name, method, f"raised {_one_line(exc)}") from exc
        if not isinstance(b, Belief):
            raise PluginError(
                self.role, self.name, method, f"returned a {type(b).__name__}, not a Belief"
            )
        if np.shape(b.x) != (self._n,):
            raise PluginError(
                self.role,
                self.name,
                method,
                f"returned a belief of shape {np.shape(b.x)}, expected ({self._n},)",
            )
        if self._has_diag:
            try:
                raw = self.obj.diagnostics  # type: ignore[attr-defined]
            except Exception as exc:
                raise PluginError(
                    self.role, self.name, "diagnostics", f"raised {_one_line(exc)}"
                ) from exc
            self.last_diagnostics = read_diagnostics(raw, role=self.role, plugin=self.name)
        return b

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        self.last_diagnostics = {}
        return self._checked("reset", lambda: self.obj.reset(x0, P0))

    def predict(self, u: FloatArray, dt: float) -> Belief:
        return self._checked("predict", lambda: self.obj.predict(u, dt))

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        return self._checked("update", lambda: self.obj.update(z, idx))

    @property
    def belief(self) -> Belief:
        return self._checked("belief", lambda: self.obj.belief)


def _has(obj: object, name: str) -> bool:
    try:
        inspect.getattr_static(obj, name)
    except AttributeError:
        return False
    return True


def _as_step_info(info: object) -> StepInfo:
    if isinstance(info, StepInfo):
        return info

    def num(name: str) -> float:
        v = getattr(info, name, math.nan)
        try:
            return float(v)
        except (TypeError, ValueError):
            return math.nan

    return StepInfo(
        rho_used=num("rho_used"),
        feasible=bool(getattr(info, "feasible", True)),
        solve_us=num("solve_us"),
        singular=bool(getattr(info, "singular", False)),
    )


def object_name(obj: object) -> str:
    """The name recorded for a plugin object passed from Python: module.QualifiedType."""
    t = type(obj)
    return f"{t.__module__}.{t.__qualname__}"


def wrap_controller(
    obj: object,
    *,
    name: str,
    n_inputs: int,
    where: str,
    record: Mapping[str, Any] | None = None,
) -> ControllerPlugin:
    """Check `obj` against PluginController and wrap it; ScenarioError when it lacks a method."""
    _require(
        obj, missing_members(obj, CONTROLLER_METHODS), role="controller", spec=name, where=where
    )
    return ControllerPlugin(obj, name=name, n_inputs=n_inputs, record=record)  # type: ignore[arg-type]


def wrap_estimator(
    obj: object,
    *,
    name: str,
    n_states: int,
    where: str,
    record: Mapping[str, Any] | None = None,
) -> EstimatorPlugin:
    """Check `obj` against PluginEstimator and wrap it; ScenarioError when it lacks a member."""
    missing = missing_members(obj, ESTIMATOR_METHODS, ESTIMATOR_ATTRIBUTES)
    _require(obj, missing, role="estimator", spec=name, where=where)
    return EstimatorPlugin(obj, name=name, n_states=n_states, record=record)  # type: ignore[arg-type]


def _factory_record(spec: str, params: Mapping[str, Any]) -> dict[str, Any]:
    return {"factory": spec, "params": copy.deepcopy(dict(params))}


def build_controller_plugin(spec: str, ctx: ControllerContext, *, source: str) -> ControllerPlugin:
    """Import the factory `spec`, call it with `ctx`, check and wrap what it returns.

    Every failure is a one-line ScenarioError "<source>: controller.factory: ...".
    """
    where = f"{source}: controller.factory"
    factory = load_factory(spec, where=where)
    obj = _call_factory(factory, ctx, spec=spec, where=where)
    return wrap_controller(
        obj, name=spec, n_inputs=ctx.model.m, where=where, record=_factory_record(spec, ctx.params)
    )


def build_estimator_plugin(spec: str, ctx: EstimatorContext, *, source: str) -> EstimatorPlugin:
    """Import the factory `spec`, call it with `ctx`, check and wrap what it returns.

    Every failure is a one-line ScenarioError "<source>: estimator.factory: ...".
    """
    where = f"{source}: estimator.factory"
    factory = load_factory(spec, where=where)
    obj = _call_factory(factory, ctx, spec=spec, where=where)
    return wrap_estimator(
        obj, name=spec, n_states=ctx.model.n, where=where, record=_factory_record(spec, ctx.params)
    )
