"""The plugin contract: a user's controller or estimator, named by "module:attribute".

docs/plugins.md is the contract for a plugin's author (every method, its arguments, their
types and units, the vehicles' state and input order, the worked examples); this module
is its code. A scenario names a factory instead of a built-in kind::

    controller:
      kind: plugin
      factory: mypackage.tracking:make_controller   # importable module : attribute
      params: {k_x: 1.0, k_y: 4.0}                   # free-form, handed to the factory

The harness imports the module (``importlib.import_module``; the module must be
importable in every process that runs the scenario: put its folder on PYTHONPATH or
install it as a package), looks the attribute up, calls it once per run with one
argument, a `ControllerContext` (or an `EstimatorContext`), and checks what it returns
without calling it: the protocol's members, each method's signature against the
arguments the loop passes (``inspect.signature(...).bind``), ``belief``, ``info`` and
``diagnostics`` not methods, an instance and not a class. No registry and no
entry-point scan: the dotted name is the whole mechanism. Every failure up to that point
(no module, an exception or ``sys.exit`` at its import, no attribute, not callable, the
factory raises or exits, the object does not conform) is a `ScenarioError` whose one line
names the scenario file, the field (``controller.factory``) and what is wrong: bad input,
refused before the run starts.

A controller plugin (`PluginController`) needs ``reset(u0)`` and
``__call__(t, belief, ref) -> u``. It may also have ``info`` (a `StepInfo`) and
``diagnostics`` (a mapping of names to floats, recorded as one series per name, at most
`MAX_DIAGNOSTICS`). An estimator plugin (`PluginEstimator`) needs ``reset(x0, P0)``,
``predict(u, dt)``, ``update(z, idx)`` (each returning a `Belief`) and ``belief``, as
`unimoto.estimators.base.Estimator`; ``diagnostics`` as above.

The loop drives a plugin through its wrapper (`ControllerPlugin`, `EstimatorPlugin`), which
holds every protection the harness has against it:

- the plugin is handed its own copies (the belief, u0; an estimator's x0, P0, u, z, idx)
  and the loop keeps a copy of an estimator's Belief, so nothing a plugin writes reaches
  the record;
- an exception (``SystemExit`` included; only KeyboardInterrupt passes) or an unusable
  value (an input that is not a real (m,) vector; a Belief whose x is not real (n,), whose
  P is not (n x n), finite, symmetric and positive semidefinite) becomes a `PluginError`
  naming the plugin and the method: the run ends with status ``plugin_error`` at that time
  and still writes its three files (exit code 1). The wrapper keeps the first error of the
  run (``error``), with the innermost frames of the exception, which the metrics record
  under ``traceback`` (harness/run.py). The status is not the suite's ``error``, which
  means a scenario that could not be loaded or built at all.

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
import itertools
import math
import os
import re
import traceback
import types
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


# Frames of a plugin's exception kept for the metrics and stderr (the innermost ones).
MAX_FRAMES = 8
_SEQUENCE = itertools.count()


@dataclass(frozen=True)
class Frame:
    """One frame of a plugin's traceback: file, line, function and the line's code."""

    file: str
    line: int
    function: str
    code: str

    def as_dict(self) -> dict[str, Any]:
        return {"file": self.file, "line": self.line, "function": self.function, "code": self.code}


class PluginError(UnimotoError):
    """A plugin raised (or returned something unusable) while the run went on.

    role: "controller" | "estimator"; plugin: its name (the factory string, or the type
    of an object passed from Python); method: where it happened ("reset", "__call__",
    "predict", "update", "belief", "info", "diagnostics"); what: one line (the exception's
    type and text, or what is wrong with the value returned). exception: the exception's
    one line, and frames its innermost MAX_FRAMES frames (file, line, function, code),
    when the plugin raised; empty for an unusable value. seq orders the errors of a run.
    """

    def __init__(
        self,
        role: str,
        plugin: str,
        method: str,
        what: str,
        *,
        exception: str = "",
        frames: tuple[Frame, ...] = (),
    ) -> None:
        super().__init__(f"{role} plugin {plugin}: {method} {what}")
        self.role = role
        self.plugin = plugin
        self.method = method
        self.what = what
        self.exception = exception
        self.frames = frames
        self.seq = next(_SEQUENCE)

    def traceback_record(self) -> dict[str, Any]:
        """What the metrics' "traceback" holds: the plugin, the method, the exception's line
        and its frames, innermost last."""
        return {
            "role": self.role,
            "plugin": self.plugin,
            "method": self.method,
            "exception": self.exception,
            "frames": [f.as_dict() for f in self.frames],
        }

    def traceback_text(self) -> str:
        """The frames as Python prints them (innermost last), for stderr."""
        lines = [f"{self.role} plugin {self.plugin}: {self.method} raised {self.exception}"]
        for f in self.frames:
            lines.append(f'  File "{f.file}", line {f.line}, in {f.function}')
            if f.code:
                lines.append(f"    {f.code}")
        return "\n".join(lines)


def _frames(exc: BaseException) -> tuple[Frame, ...]:
    """The innermost MAX_FRAMES frames of `exc`, without the wrapper's own (this file)."""
    here = os.path.normcase(os.path.abspath(__file__))
    entries = [
        e
        for e in traceback.extract_tb(exc.__traceback__)
        if os.path.normcase(os.path.abspath(e.filename)) != here
    ]
    return tuple(
        Frame(e.filename, e.lineno or 0, e.name, (e.line or "").strip())
        for e in entries[-MAX_FRAMES:]
    )


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    if len(text) > 200:
        text = text[:197] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def raised(role: str, plugin: str, method: str, exc: BaseException) -> PluginError:
    """The PluginError of an exception (SystemExit included) a plugin raised in `method`."""
    line = _one_line(exc)
    return PluginError(role, plugin, method, f"raised {line}", exception=line, frames=_frames(exc))


# What a plugin call lets through: Ctrl-C (the command's own handling of it). SystemExit
# and every other exception a plugin raises is its failure: status plugin_error.
PASS_THROUGH = (KeyboardInterrupt,)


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


# How the loop calls each protocol method: the names of the arguments it passes,
# positionally (docs/plugins.md).
CONTROLLER_CALLS = {"reset": ("u0",), "__call__": ("t", "belief", "ref")}
ESTIMATOR_CALLS = {"reset": ("x0", "P0"), "predict": ("u", "dt"), "update": ("z", "idx")}
# Members read as values after each call: a property or an attribute, never a method.
VALUE_MEMBERS = ("belief", "info", "diagnostics")


def signature_problems(obj: object, calls: Mapping[str, tuple[str, ...]]) -> list[str]:
    """What keeps `obj` from being called as the loop calls it (nothing is called).

    Each method must accept the loop's positional arguments (`inspect.signature(...).bind`);
    a class in place of an instance, and a `belief`, `info` or `diagnostics` defined as a
    method (the loop reads them as values), are refused too. A callable without a signature
    (a builtin) is taken as it is.
    """
    if isinstance(obj, type):
        return ["is a class, not an instance"]
    problems = []
    for method, args in calls.items():
        try:
            fn: Any = obj if method == "__call__" else getattr(obj, method)
            sig = inspect.signature(fn)
        except (TypeError, ValueError, AttributeError):
            continue
        except BaseException as exc:  # noqa: BLE001 - a property of the plugin's that exits
            if isinstance(exc, PASS_THROUGH):
                raise
            problems.append(f"{method}: looking it up raised {_one_line(exc)}")
            continue
        try:
            sig.bind(*args)
        except TypeError as exc:
            problems.append(
                f"{method}{sig} cannot be called as {method}({', '.join(args)}) ({exc})"
            )
    for name in VALUE_MEMBERS:
        try:
            member = inspect.getattr_static(obj, name)
        except AttributeError:
            continue
        if isinstance(member, types.FunctionType | staticmethod | classmethod):
            problems.append(
                f"{name} is a method; the harness reads it as a value: make it a @property "
                "or an attribute"
            )
    return problems


# ---------------------------------------------------------------------------
# Loading "module:attribute"


def load_factory(spec: str, *, where: str) -> Callable[..., Any]:
    """The callable that `spec` ("package.module:attribute[.attribute]") names.

    `where` prefixes every error: "<file>: controller.factory". Raises ScenarioError
    (one line) when the module cannot be imported (an exception or sys.exit at its import
    included), the attribute is missing, or it is not callable.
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
    except BaseException as exc:  # a syntax error, any exception or sys.exit at its import
        if isinstance(exc, PASS_THROUGH):
            raise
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
    except BaseException as exc:  # sys.exit in the factory is a failure to build too
        if isinstance(exc, PASS_THROUGH):
            raise
        raise ScenarioError(f"{where}: {spec!r} raised {_one_line(exc)}") from None


def _require(obj: object, missing: list[str], *, role: str, spec: str, where: str) -> None:
    if missing:
        raise ScenarioError(
            f"{where}: {spec!r} returned a {type(obj).__name__} without "
            f"{', '.join(missing)} (the {role} protocol of unimoto.harness.plugins)"
        )


def _conform(obj: object, calls: Mapping[str, tuple[str, ...]], *, spec: str, where: str) -> None:
    problems = signature_problems(obj, calls)
    if problems and isinstance(obj, type):
        raise ScenarioError(
            f"{where}: {spec!r} returned the class {obj.__name__}, not an instance "
            f"(return {obj.__name__}(...))"
        )
    if problems:
        raise ScenarioError(
            f"{where}: {spec!r} returned a {type(obj).__name__} whose {problems[0]} "
            "(docs/plugins.md)"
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
    try:
        items = list(raw.items())
    except BaseException as exc:
        if isinstance(exc, PASS_THROUGH):
            raise
        raise raised(role, plugin, "diagnostics", exc) from exc
    for key, value in items:
        if not isinstance(key, str) or not _DIAG_NAME.match(key):
            raise PluginError(
                role, plugin, "diagnostics", f"name {key!r} is not letters, digits and _"
            )
        if isinstance(value, complex | np.complexfloating):
            raise PluginError(role, plugin, "diagnostics", f"[{key!r}] is complex, not real")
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
# What a plugin is handed: its own copies, so that nothing it writes reaches the harness


def read_only(a: object) -> FloatArray:
    """A float64 copy of `a` that cannot be written (writing raises ValueError): for the
    fixed arrays of a plugin's context."""
    out = np.array(a, dtype=np.float64)
    out.flags.writeable = False
    return out


def private(a: object) -> FloatArray:
    """A float64 copy of `a`, the plugin's own: what it writes into it stays there."""
    return np.array(a, dtype=np.float64)


def private_belief(b: Belief) -> Belief:
    """A copy of `b` whose arrays are the receiver's own (what a controller plugin is
    handed, and what the loop gets of an estimator plugin's belief).

    With no estimator the loop's belief holds the true state and the recorded velocity,
    and with a built-in estimator the filter's own arrays: a plugin writing into them would
    change the run's record (or the filter), so it gets this copy. Cost: three small
    copies per call (docs/plugins.md, "What it costs").
    """
    vel = None if b.velocity is None else private(b.velocity)
    return Belief(private(b.x), private(b.P), vel)


def _real_vector(raw: object, m: int) -> tuple[FloatArray | None, str]:
    """(raw as an (m,) float64 copy, "") or (None, why it is not one)."""
    try:
        a = np.asarray(raw)
    except Exception as exc:  # a ragged list, an object whose __array__ raises
        return None, f"returned a {type(raw).__name__} that is not an array ({_one_line(exc)})"
    if a.dtype.kind not in "fiu":
        what = {"c": "complex", "O": "object", "b": "boolean"}.get(a.dtype.kind, str(a.dtype))
        return None, f"returned {what} values (dtype {a.dtype}), not real numbers"
    if a.shape != (m,):
        return None, f"returned shape {a.shape}, expected ({m},)"
    return np.array(a, dtype=np.float64), ""


# Tolerances of the covariance check: |P - P'| <= SYMMETRY_RTOL * max|P|, and P plus
# PSD_RTOL * max|P| on its diagonal has a Cholesky factor (P >= 0 to rounding).
SYMMETRY_RTOL = 1e-8
PSD_RTOL = 1e-9


def covariance_problem(P: object, n: int, *, values: bool = True) -> str:
    """Why P is not an (n x n) real symmetric positive semidefinite covariance ("" if it is).

    values False: the shape and dtype only (for a belief whose x is not finite: the loop
    ends that run as diverged, and a covariance of NaN is no more wrong than its x).
    Four small numpy reductions and one Cholesky factorization (docs/plugins.md gives the
    cost).
    """
    try:
        a = np.asarray(P)
    except Exception as exc:
        return f"covariance P is not an array ({_one_line(exc)})"
    if a.dtype.kind not in "fiu":
        return f"covariance P has dtype {a.dtype}, not real numbers"
    if a.shape != (n, n):
        return f"covariance P has shape {a.shape}, expected ({n}, {n})"
    if not values or n == 0:
        return ""
    a = a.astype(np.float64, copy=False)
    scale = float(np.abs(a).max())
    if not math.isfinite(scale):  # NaN propagates through max, as inf does
        return "covariance P is not finite"
    asym = float(np.abs(a - a.T).max())
    if asym > SYMMETRY_RTOL * scale:
        return f"covariance P is not symmetric (max |P - P'| = {asym:.3g}, max |P| = {scale:.3g})"
    shifted = a + a.T  # 2 P, symmetric to the last bit; its diagonal gets the jitter
    shifted.flat[:: n + 1] += 2.0 * PSD_RTOL * scale + 1e-300
    try:
        np.linalg.cholesky(shifted)
    except np.linalg.LinAlgError:
        low = float(np.linalg.eigvalsh(0.5 * (a + a.T))[0])
        return f"covariance P is not positive semidefinite (smallest eigenvalue {low:.3g})"
    return ""


# ---------------------------------------------------------------------------
# The wrappers the loop drives: every protection of the harness against a plugin is here


class _Wrapper:
    """What both wrappers share: the name, the record, and the first error of a run."""

    role = ""

    def __init__(self, obj: object, *, name: str, record: Mapping[str, Any] | None) -> None:
        self.obj = obj
        self.name = name
        self.record: dict[str, Any] = dict(record or {"object": name})
        self._has_diag = _has(obj, "diagnostics")
        self.last_diagnostics: dict[str, float] = {}
        # The first PluginError of this run (its traceback goes into the metrics).
        self.error: PluginError | None = None

    def _keep(self, err: PluginError) -> PluginError:
        if self.error is None:
            self.error = err
        return err

    def _fail(self, method: str, what: str) -> PluginError:
        return self._keep(PluginError(self.role, self.name, method, what))

    def _raised(self, method: str, exc: BaseException) -> PluginError:
        return self._keep(raised(self.role, self.name, method, exc))

    def _call(self, method: str, call: Callable[[], Any]) -> Any:
        """call(), with any exception it raises (SystemExit too) as a PluginError."""
        try:
            return call()
        except BaseException as exc:
            if isinstance(exc, PASS_THROUGH):
                raise
            raise self._raised(method, exc) from exc

    def _read_diagnostics(self) -> None:
        if self._has_diag:
            raw = self._call("diagnostics", lambda: self.obj.diagnostics)  # type: ignore[attr-defined]
            try:
                self.last_diagnostics = read_diagnostics(raw, role=self.role, plugin=self.name)
            except PluginError as err:
                raise self._keep(err) from None


class ControllerPlugin(_Wrapper):
    """A controller plugin behind the harness's Controller protocol (controllers/base.py).

    Each call is checked: an exception (SystemExit included), an input that is not a real
    (m,) vector, or diagnostics that are not numbers become a PluginError naming the plugin
    and the method. The plugin is handed read-only copies (u0, the belief), so it cannot
    change what the harness records.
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
        super().__init__(obj, name=name, record=record)
        self.obj: PluginController = obj
        self._m = n_inputs
        self._has_info = _has(obj, "info")
        self.info = StepInfo()

    def reset(self, u0: FloatArray) -> None:
        self.error = None
        u0_view = private(u0)
        self._call("reset", lambda: self.obj.reset(u0_view))
        self.info = StepInfo()
        self.last_diagnostics = {}

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        view = private_belief(belief)
        raw = self._call("__call__", lambda: self.obj(t, view, ref))
        u, why = _real_vector(raw, self._m)
        if u is None:
            raise self._fail("__call__", why)
        if self._has_info:
            info = self._call("info", lambda: self.obj.info)  # type: ignore[attr-defined]
            self.info = _as_step_info(info)
        self._read_diagnostics()
        return u


class EstimatorPlugin(_Wrapper):
    """An estimator plugin behind the harness's Estimator protocol (estimators/base.py).

    Checked and recorded as ControllerPlugin is; each Belief it returns must have x of
    shape (n,), real, and (while x is finite) a covariance P that is (n x n), finite,
    symmetric and positive semidefinite (`covariance_problem`), else a PluginError. Its
    inputs are its own copies, and the loop gets a copy of its Belief.
    """

    role = "estimator"

    def __init__(
        self,
        obj: PluginEstimator,
        *,
        name: str,
        n_states: int,
        record: Mapping[str, Any] | None = None,
    ) -> None:
        super().__init__(obj, name=name, record=record)
        self.obj: PluginEstimator = obj
        self._n = n_states

    def _checked(self, method: str, call: Callable[[], object]) -> Belief:
        b = self._call(method, call)
        if not isinstance(b, Belief):
            raise self._fail(method, f"returned a {type(b).__name__}, not a Belief")
        n = self._n
        x = np.asarray(b.x)
        if x.dtype.kind not in "fiu" or x.shape != (n,):
            raise self._fail(
                method,
                f"returned a belief x of shape {x.shape} and dtype {x.dtype}, expected ({n},) real",
            )
        # A non-finite estimate is the loop's to judge (status diverged): only P's shape then.
        why = covariance_problem(b.P, n, values=bool(np.all(np.isfinite(x))))
        if why:
            raise self._fail(method, f"returned a belief whose {why}")
        vel = b.velocity
        if vel is not None:
            v = np.asarray(vel)
            if v.dtype.kind not in "fiu" or v.shape != (2,):
                raise self._fail(method, f"returned a belief velocity of shape {v.shape}")
        self._read_diagnostics()
        return private_belief(b)

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        self.error = None
        self.last_diagnostics = {}
        x0_view, P0_view = private(x0), private(P0)
        return self._checked("reset", lambda: self.obj.reset(x0_view, P0_view))

    def predict(self, u: FloatArray, dt: float) -> Belief:
        u_view = private(u)
        return self._checked("predict", lambda: self.obj.predict(u_view, float(dt)))

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        z_view = private(z)
        idx_view: Any = np.array(idx, dtype=np.intp)  # integer indices into the state
        return self._checked("update", lambda: self.obj.update(z_view, idx_view))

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
    """Check `obj` against PluginController (members and signatures) and wrap it;
    ScenarioError (one line) when it lacks a method or one cannot be called as the loop
    calls it."""
    _require(
        obj, missing_members(obj, CONTROLLER_METHODS), role="controller", spec=name, where=where
    )
    _conform(obj, CONTROLLER_CALLS, spec=name, where=where)
    return ControllerPlugin(obj, name=name, n_inputs=n_inputs, record=record)  # type: ignore[arg-type]


def wrap_estimator(
    obj: object,
    *,
    name: str,
    n_states: int,
    where: str,
    record: Mapping[str, Any] | None = None,
) -> EstimatorPlugin:
    """Check `obj` against PluginEstimator (members and signatures) and wrap it;
    ScenarioError (one line) when it lacks a member or a method cannot be called as the
    loop calls it."""
    missing = missing_members(obj, ESTIMATOR_METHODS, ESTIMATOR_ATTRIBUTES)
    _require(obj, missing, role="estimator", spec=name, where=where)
    _conform(obj, ESTIMATOR_CALLS, spec=name, where=where)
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
