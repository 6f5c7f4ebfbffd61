"""One run: build the scenario, run the loop (harness/loop.py), write the outputs.

`run(scenario=..., out_dir=...)` always leaves three files behind, each written
under a temporary name and renamed when complete: the recording (.rrd), the
arrays (.npz) and, last, the metrics (.json). The folder is checked before the
run (harness/output/atomic.py: check_out_dir), and a previous .json of the same
name is removed before the new .rrd is written, so a .json on disk always means
that its .rrd and .npz are whole, even after a kill -9. A run that fails (the vehicle
falls, the Riccati equation is infeasible with on_infeasible: error, the state
goes NaN, a plugin raises, the process is interrupted) still writes all three, and
the metrics say what happened. With out_dir None nothing is written: the Outcome
holds the same metrics and arrays in memory (the Python API's interactive use).

Statuses: ok, fell, diverged, infeasible, interrupted, plugin_error (a plugin
controller or estimator raised or returned an unusable value; unimoto.harness.plugins).
"""

from __future__ import annotations

import json
import signal
import sys
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from unimoto.harness import perturbations
from unimoto.harness.build import Setup, build
from unimoto.harness.loop import LoopResult, StopFlag, simulate
from unimoto.harness.output import metrics as metrics_mod
from unimoto.harness.output.arrays import RunArrays, save_arrays
from unimoto.harness.output.assessment import assess
from unimoto.harness.output.atomic import (
    check_out_dir,
    remove_stale_parts,
    write_atomic,
    write_text_atomic,
)
from unimoto.harness.output.l2_gain import error_weights, l2_gain
from unimoto.harness.output.provenance import fingerprint
from unimoto.harness.pipeline import warm
from unimoto.harness.plants.cache import PlantCache
from unimoto.harness.scenario import MAX_NAME, Scenario, one_line, to_yaml
from unimoto.models.base import FloatArray
from unimoto.models.errors import EstimatorError, ScenarioError
from unimoto.models.kernel import BackendChoice

if TYPE_CHECKING:
    from unimoto.harness.plugins import PluginError


class ArraysView(Mapping[str, np.ndarray]):
    """A run's arrays, read-only: a mapping from each array's name to a view that cannot be
    written (writing raises ValueError); iterating gives the names.

    The names are those of unimoto.harness.output.arrays.RunArrays that hold an array in
    this run (t, x, x_ref, u, u_ref, vel, rho_used, solve_us, feasible, singular; x_hat,
    vel_hat, P_hat, ... where they apply). Every field is also an attribute: `a.x` is
    `a["x"]`, a field that does not apply is None (`a.x_hat` without an estimator), and
    the non-array fields (state_names, input_names, angle_states, body_names, geoms) are
    there as they are. `diagnostics` is a read-only mapping of the plugins' series.
    `copy()` gives a writable RunArrays of copies.
    """

    __slots__ = ("_arrays", "_views", "diagnostics")

    def __init__(self, arrays: RunArrays) -> None:
        self._arrays = arrays
        views: dict[str, np.ndarray] = {}
        for name, value in vars(arrays).items():
            if isinstance(value, np.ndarray):
                views[name] = _frozen_view(value)
        self._views = views
        self.diagnostics: Mapping[str, np.ndarray] = MappingProxyType(
            {k: _frozen_view(v) for k, v in arrays.diagnostics.items()}
        )

    def __getitem__(self, name: str) -> np.ndarray:
        return self._views[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._views)

    def __len__(self) -> int:
        return len(self._views)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        views = object.__getattribute__(self, "_views")
        if name in views:
            return views[name]
        arrays = object.__getattribute__(self, "_arrays")
        if name in vars(arrays):
            value = getattr(arrays, name)
            if isinstance(value, list):  # geoms: the scene, as a tuple
                return tuple(value)
            return value  # None for an array that does not apply, or immutable metadata
        raise AttributeError(f"the run's arrays have no {name!r}")

    def __repr__(self) -> str:
        return f"ArraysView({', '.join(self._views)})"

    def copy(self) -> RunArrays:
        """A writable RunArrays holding copies of every array."""
        import copy

        return copy.deepcopy(self._arrays)


def _frozen_view(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


@dataclass(frozen=True)
class Outcome:
    """What one run gives back (`unimoto.run` returns it).

    metrics: the metrics JSON's content (docs/metrics.md): status, message, rmse,
      late_rmse, ...; figures that are not finite are None.
    json_path, rrd_path, npz_path: the three files written, or None when the run wrote
      nothing (out_dir None).
    arrays: the run's float64 arrays as a read-only mapping (ArraysView): name -> array,
      N samples at the control steps; the properties below are its main ones.
    """

    metrics: dict[str, Any]
    json_path: Path | None
    rrd_path: Path | None
    npz_path: Path | None
    arrays: ArraysView = field(repr=False)

    @property
    def status(self) -> str:
        """ok, fell, diverged, infeasible, interrupted or plugin_error."""
        return str(self.metrics["status"])

    @property
    def rmse(self) -> dict[str, float | None]:
        """RMSE of each state over the run (angles wrapped)."""
        return dict(self.metrics["rmse"])

    @property
    def t(self) -> FloatArray:
        """(N,) simulated time [s]."""
        return self.arrays["t"]

    @property
    def x(self) -> FloatArray:
        """(N x n) true state, in the model's state order (`state_names`)."""
        return self.arrays["x"]

    @property
    def x_ref(self) -> FloatArray:
        """(N x n) reference state."""
        return self.arrays["x_ref"]

    @property
    def x_hat(self) -> FloatArray | None:
        """(N x n) the estimator's estimate, None when none runs."""
        return self.arrays.get("x_hat")

    @property
    def u(self) -> FloatArray:
        """(N x m) applied input, held from t[k] to t[k+1] (`input_names`)."""
        return self.arrays["u"]

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(self.arrays.state_names)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(self.arrays.input_names)


def run(
    *,
    scenario: Scenario,
    out_dir: Path | None,
    stop: StopFlag | None = None,
    progress: bool = False,
    source: str = "",
    plants: PlantCache | None = None,
    controller: object | None = None,
    estimator: object | None = None,
    backend: BackendChoice = "auto",
    fill_cache: bool = False,
) -> Outcome:
    """Build, simulate and write the outputs of one scenario (out_dir None: write nothing).

    A scenario that validates but cannot be built (bad waypoints, an estimator
    that refuses its settings, a plugin factory that does not import, call or conform)
    raises ScenarioError naming `source`, before any output is written.

    controller / estimator: an object to use in place of the scenario's (a plugin passed
    from Python, unimoto.harness.plugins' protocols); the scenario still fixes the rest
    (for an estimator object, the sensors of `estimator.measure`, which must not be
    kind none). Such a run is not the scenario's own: its name, and the stem of its
    files, is `object_run_name` (NAME+Type), so it never overwrites the built-in run's.

    A plugin that fails ends the run with status plugin_error; when it raised, its
    innermost frames go into the metrics' "traceback" and to stderr.

    backend: "compiled", "interpreted" (models/kernel.py: the same kernels, the same
    figures) or "auto" (compiled when the disk cache holds this run's compiled step, else
    interpreted while a process of its own compiles it: harness/pipeline/warm.py). That
    process starts only with fill_cache (the `unimoto run` command sets it); otherwise an
    "auto" run with a cold cache just runs interpreted.
    """
    where = source or scenario.name or "run"
    if controller is not None or estimator is not None:
        scenario = scenario.model_copy(
            update={"name": object_run_name(scenario.name or "run", controller, estimator)}
        )
    name = scenario.name or "run"
    paths = None
    if out_dir is not None:
        check_out_dir(out_dir)
        paths = (out_dir / f"{name}.json", out_dir / f"{name}.rrd", out_dir / f"{name}.npz")
    wall0 = time.perf_counter()
    try:
        setup = build(scenario, plants, source=where)
        _check_start(scenario, setup)
    except (ValueError, EstimatorError) as exc:
        raise ScenarioError(one_line(f"{where}: {exc}")) from None
    _substitute(setup, controller, estimator, where=where)
    if paths is not None:
        assert out_dir is not None
        out_dir.mkdir(parents=True, exist_ok=True)
        for p in paths:
            remove_stale_parts(p)  # left by a run of this name that was killed
    old_err = np.seterr(all="ignore")
    try:
        loop = simulate(
            scenario,
            setup,
            backend=backend,
            stop=stop,
            progress=progress,
            on_cold=_fill_cache if fill_cache else None,
        )
    finally:
        np.seterr(**old_err)
    return _outcome(scenario, setup, loop, paths, wall0)


def outcome_of(
    scenario: Scenario, setup: Setup, loop: LoopResult, out_dir: Path | None, *, wall0: float
) -> Outcome:
    """The Outcome of a loop run elsewhere (an environment's episode: harness/gym), its
    metrics and, with out_dir, its three files, as `run` makes them; wall0: when it began
    (time.perf_counter)."""
    name = scenario.name or "run"
    paths = None
    if out_dir is not None:
        check_out_dir(out_dir)
        paths = (out_dir / f"{name}.json", out_dir / f"{name}.rrd", out_dir / f"{name}.npz")
        out_dir.mkdir(parents=True, exist_ok=True)
        for p in paths:
            remove_stale_parts(p)
    return _outcome(scenario, setup, loop, paths, wall0)


def _outcome(
    scenario: Scenario,
    setup: Setup,
    loop: LoopResult,
    paths: tuple[Path, Path, Path] | None,
    wall0: float,
) -> Outcome:
    """The metrics of a finished loop, and its files where paths are given."""
    ctrl = setup.controller
    assessed = assess(
        loop.arrays, u_min=getattr(ctrl, "u_min", None), u_max=getattr(ctrl, "u_max", None)
    )
    scenario_yaml = to_yaml(scenario)
    metrics = _metrics(scenario, setup, loop, assessed.entries, paths, scenario_yaml, wall0)
    error = plugin_error_of(setup) if loop.status == "plugin_error" else None
    if error is not None and error.frames:
        metrics["traceback"] = error.traceback_record()
        # One write, its newline included: print() writes the newline apart, and a sweep's
        # workers share stderr, so another's line could be glued onto the last frame's.
        sys.stderr.write(f"unimoto: {error.traceback_text()}\n")
        sys.stderr.flush()
    if paths is None:
        metrics["wall_time_s"] = time.perf_counter() - wall0
        metrics["timing"] = {"loop_s": loop.loop_wall_s, **loop.stage_s}
        return Outcome(metrics_mod.clean(metrics), None, None, None, ArraysView(loop.arrays))
    return _write(paths, loop, metrics, assessed.series, scenario_yaml, wall0)


def _fill_cache(scn: Scenario) -> None:
    """A cold "auto" run: start compiling its step in the background, and say so."""
    import sys

    if warm.start(scn):
        print(
            "unimoto: this run's compiled step is not cached yet: it runs interpreted (the "
            f"same figures) while a background process compiles it ({warm.log_path()})",
            file=sys.stderr,
            flush=True,
        )


def _metrics(
    scenario: Scenario,
    setup: Setup,
    loop: LoopResult,
    assessed: dict[str, Any],
    paths: tuple[Path, Path, Path] | None,
    scenario_yaml: str,
    wall0: float,
) -> dict[str, Any]:
    """The metrics of a finished loop (docs/metrics.md), in the JSON's order."""
    arrays = loop.arrays
    plugins = _plugin_records(setup, arrays)
    return {
        "scenario": scenario.name or "run",
        "vehicle": scenario.vehicle,
        "plant": scenario.plant.kind,
        "controller": "plugin" if "controller" in plugins else scenario.controller.kind,
        "estimator": "plugin" if "estimator" in plugins else scenario.estimator.kind,
        **({"plugins": plugins} if plugins else {}),
        "seed": scenario.seed,
        # How the one source ran (models/kernel.py): "compiled" or "interpreted"; and
        # whether each step was one call of the built-in stages ("fused") or a plugin ran
        # between them ("staged").
        "backend": loop.backend,
        "pipeline": "fused" if loop.fused else "staged",
        "status": loop.status,
        "message": loop.message,
        "sim_time_s": float(arrays.t[-1]) if len(arrays.t) else 0.0,
        # Until the recording: the copy in the .rrd has this; the JSON the whole run's.
        "wall_time_s": time.perf_counter() - wall0,
        **metrics_mod.tracking_metrics(setup.model, arrays, duration=scenario.duration),
        "riccati": metrics_mod.riccati_metrics(arrays),
        # Each injected perturbation with its parameters (a list only where there are any,
        # so older runs' JSON keeps its keys); the pushes' d(t) is the .npz's d_wrench.
        **(
            {"perturbations": perturbations.describe(scenario, setup.road)}
            if scenario.disturbance.perturbations
            else {}
        ),
        **_delivered_gain(scenario, setup, arrays),
        **assessed,
        **_outcome_extras(loop),
        "warnings": _warnings(scenario, loop),
        # The files' paths; a run that writes nothing (out_dir None) has no such keys.
        **({"recording": str(paths[1]), "arrays": str(paths[2])} if paths else {}),
        # The resolved scenario, for `compare` to name the settings in which runs differ.
        "settings": scenario.model_dump(mode="json"),
        "provenance": fingerprint(scenario_yaml),
    }


def _delivered_gain(scenario: Scenario, setup: Setup, arrays: RunArrays) -> dict[str, Any]:
    """{"l2_gain": ...} of a run with injected forces (harness/output/l2_gain.py), else {}."""
    q, _ = error_weights(scenario.controller, scenario.vehicle)
    rho = getattr(scenario.controller, "rho", None)
    gain = l2_gain(
        setup.model, arrays, q, list(scenario.disturbance.perturbations),
        rho=None if rho is None or scenario.controller.kind != "hinf" else float(rho),
    )  # fmt: skip
    return {} if gain is None else {"l2_gain": gain}


def _warnings(scenario: Scenario, loop: LoopResult) -> list[str]:
    """What a reader must know about the configuration (states the sensors cannot see)."""
    obs = loop.observability
    if not (obs and obs["unobservable"]):
        return []
    names = ", ".join(obs["unobservable"])
    chans = ", ".join(getattr(scenario.estimator, "measure", ()))
    return [
        f"unobservable with measured channels [{chans}]: {names} "
        "(the observability matrix of the linearized model is rank deficient)"
    ]


def _write(
    paths: tuple[Path, Path, Path],
    loop: LoopResult,
    metrics: dict[str, Any],
    series: dict[str, FloatArray],
    scenario_yaml: str,
    wall0: float,
) -> Outcome:
    """Write the .rrd, the .npz and, last, the .json of a run (atomically, each)."""
    from unimoto.harness.output.recording import write_recording

    json_path, rrd_path, npz_path = paths
    arrays = loop.arrays
    # Until the new .json, no .json: a reader never pairs an old one with new files.
    json_path.unlink(missing_ok=True)
    rec_s = write_recording(
        rrd_path,
        arrays,
        scenario_yaml=scenario_yaml,
        metrics=metrics_mod.clean(metrics),
        series=series,
    )
    write_atomic(npz_path, lambda tmp: save_arrays(tmp, arrays))
    metrics["wall_time_s"] = time.perf_counter() - wall0
    metrics["timing"] = {"loop_s": loop.loop_wall_s, **loop.stage_s, "recording_s": rec_s}
    metrics = metrics_mod.clean(metrics)
    write_text_atomic(json_path, json.dumps(metrics, indent=2) + "\n")
    return Outcome(metrics, json_path, rrd_path, npz_path, ArraysView(arrays))


def _check_start(scn: Scenario, setup: Setup) -> None:
    """EstimatorError when the H-infinity Kalman filter refuses its initial covariance.

    The loop resets the filter at t = 0 with P0 = initial_std^2 I; a theta too large for
    that P0 is a setting no run can use (bad input), so it is refused here, before any
    output, instead of ending a run at t = 0.
    """
    from unimoto.estimators.hinf_kf import HInfinityKF

    est = setup.estimator
    if isinstance(est, HInfinityKF) and est.theta > 0.0:
        n = setup.model.n
        try:
            est.reset(np.zeros(n), np.eye(n) * float(scn.estimator.initial_std) ** 2)
        except EstimatorError as exc:
            raise EstimatorError(f"estimator.theta: {exc}") from None


def _substitute(
    setup: Setup, controller: object | None, estimator: object | None, *, where: str
) -> None:
    """Put objects passed from Python in place of the built controller / estimator."""
    from unimoto.harness.plugins import object_name, wrap_controller, wrap_estimator

    if controller is not None:
        setup.controller = wrap_controller(
            controller,
            name=object_name(controller),
            n_inputs=setup.model.m,
            where=f"{where}: controller",
        )
    if estimator is not None:
        if setup.estimator is None:
            raise ScenarioError(
                f"{where}: estimator: an estimator object needs the scenario's sensors "
                "(estimator.kind other than none, with estimator.measure)"
            )
        setup.estimator = wrap_estimator(
            estimator,
            name=object_name(estimator),
            n_states=setup.model.n,
            where=f"{where}: estimator",
        )


def object_run_name(name: str, controller: object | None, estimator: object | None) -> str:
    """The name of a run of `name` with objects passed from Python in place of its
    controller and/or estimator: NAME+ControllerType(+EstimatorType), the types' names
    kept to ASCII letters, digits, '_' and '-', NAME cut so that the whole fits MAX_NAME
    bytes."""

    def tag(obj: object) -> str:
        text = "".join(
            c if (c.isascii() and c.isalnum()) or c in "_-" else "_" for c in type(obj).__name__
        )
        return (text.strip("_") or "object")[:60]

    suffix = "".join(f"+{tag(o)}" for o in (controller, estimator) if o is not None)
    while name[1:] and len((name + suffix).encode("utf-8", "surrogatepass")) > MAX_NAME:
        name = name[:-1]
    return name + suffix


def plugin_error_of(setup: Setup) -> PluginError | None:
    """The first PluginError the run's plugin wrappers kept (None when none did)."""
    from unimoto.harness.plugins import ControllerPlugin, EstimatorPlugin

    errors = [
        part.error
        for part in (setup.controller, setup.estimator)
        if isinstance(part, ControllerPlugin | EstimatorPlugin) and part.error is not None
    ]
    return min(errors, key=lambda e: e.seq) if errors else None


def _plugin_records(setup: Setup, arrays: RunArrays) -> dict[str, Any]:
    """What the metrics say of each plugin: factory (or object), params, diagnostic names."""
    from unimoto.harness.plugins import ControllerPlugin, EstimatorPlugin

    out: dict[str, Any] = {}
    for part in (setup.controller, setup.estimator):
        if isinstance(part, ControllerPlugin | EstimatorPlugin):
            prefix = f"{part.role}."
            names = [k[len(prefix) :] for k in arrays.diagnostics if k.startswith(prefix)]
            out[part.role] = {**part.record, "diagnostics": names}
    return out


def _outcome_extras(loop: LoopResult) -> dict[str, Any]:
    """The loop's optional figures, in the metrics' order: failure time, observability,
    the flatness controller's singular steps."""
    out: dict[str, Any] = {}
    if loop.failure is not None and loop.failure.status != "interrupted":
        out["failed_at_s"] = loop.failure.t
    if loop.observability is not None:
        out["observability"] = loop.observability
    if loop.singular_events is not None:
        out["singular_events"] = loop.singular_events
    return out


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
