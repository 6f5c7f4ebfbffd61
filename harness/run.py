"""One run: build the scenario, run the loop (harness/loop.py), write the outputs.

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
from typing import Any

import numpy as np

from unimoto.harness.build import build
from unimoto.harness.loop import LoopResult, StopFlag, simulate
from unimoto.harness.output import metrics as metrics_mod
from unimoto.harness.output.arrays import RunArrays, save_arrays
from unimoto.harness.output.atomic import write_atomic, write_text_atomic
from unimoto.harness.plants.cache import PlantCache
from unimoto.harness.scenario import Scenario, to_yaml
from unimoto.models.errors import EstimatorError, ScenarioError


@dataclass
class Outcome:
    metrics: dict[str, Any]
    json_path: Path
    rrd_path: Path
    npz_path: Path
    arrays: RunArrays = field(repr=False)


def run(
    *,
    scenario: Scenario,
    out_dir: Path,
    stop: StopFlag | None = None,
    progress: bool = False,
    source: str = "",
    plants: PlantCache | None = None,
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
        setup = build(scenario, plants)
    except (ValueError, EstimatorError) as exc:
        raise ScenarioError(f"{source or name}: {exc}") from None
    old_err = np.seterr(all="ignore")
    try:
        loop = simulate(scenario, setup, stop=stop, progress=progress)
    finally:
        np.seterr(**old_err)
    arrays = loop.arrays
    m = metrics_mod.tracking_metrics(setup.model, arrays, duration=scenario.duration)
    warnings: list[str] = []
    obs = loop.observability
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
        "status": loop.status,
        "message": loop.message,
        "sim_time_s": float(arrays.t[-1]) if len(arrays.t) else 0.0,
        # Until the recording: the copy in the .rrd has this; the JSON the whole run's.
        "wall_time_s": time.perf_counter() - wall0,
        **m,
        "riccati": metrics_mod.riccati_metrics(arrays),
        **_outcome_extras(loop),
        "warnings": warnings,
        "recording": str(rrd_path),
        "arrays": str(npz_path),
    }
    rec_s = write_recording(
        rrd_path, arrays, scenario_yaml=to_yaml(scenario), metrics=metrics_mod.clean(metrics)
    )
    write_atomic(npz_path, lambda tmp: save_arrays(tmp, arrays))
    metrics["wall_time_s"] = time.perf_counter() - wall0
    metrics["timing"] = {"loop_s": loop.loop_wall_s, **loop.stage_s, "recording_s": rec_s}
    metrics = metrics_mod.clean(metrics)
    write_text_atomic(json_path, json.dumps(metrics, indent=2) + "\n")
    return Outcome(metrics, json_path, rrd_path, npz_path, arrays)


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
