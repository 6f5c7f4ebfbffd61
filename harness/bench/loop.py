"""Benchmarks of whole runs, measured side by side in one process (or its children).

- loop and run against the run's physics: the 30 s motorcycle lane change and the 40 s
  unicycle circle, on the compiled path and on the reference path, against (a) the replay
  of the run's own recorded controls with gravity on (replay.py: the physics the run needs)
  and (b) gravity-off stepping of the same model for the same simulated time (bare.py:
  contact-free physics, reported as such);
- sweeps of 16 cells: --jobs 2 on the compiled against the reference path, and --jobs 2
  against --jobs 1;
- the peak resident memory of a 60 s motorcycle run and the start-up the compiled kernels
  add with a warm disk cache (fresh child processes).

The compiled run and the replay are each timed REPEATS times, each sweep SWEEP_REPEATS
times, and the fastest kept.
Figures are ratios of times taken in the same run of the benchmark, so they mean
something on a shared, noisy machine; absolute seconds are printed for context.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from unimoto.harness import compiled, shipped
from unimoto.harness.scenario import Scenario, validate

# Timed repeats of the compiled run and of the replay; each figure is the fastest (timeit's
# rule: a shared machine only adds time).
REPEATS = 3
# Repeats of each sweep (a fresh process of 8-20 s each).
SWEEP_REPEATS = 2

# The shipped scenarios the issue names: what users run.
VEHICLES = {"motorcycle": "motorcycle_lane_change", "unicycle": "unicycle_circle"}


def _tree(name: str) -> dict[str, Any]:
    tree = yaml.safe_load(shipped.scenarios_dir().joinpath(f"{name}.yaml").read_text())
    assert isinstance(tree, dict)
    return tree


def _scenario(tree: dict[str, Any], **changes: Any) -> Scenario:
    t = yaml.safe_load(yaml.safe_dump(tree))
    t.update(changes)
    return validate(t, source="<bench>")


@contextmanager
def _path(flag: str) -> Iterator[None]:
    """UNIMOTO_COMPILED=flag for the duration (the compiled or the reference path)."""
    old = os.environ.get(compiled.ENV)
    os.environ[compiled.ENV] = flag
    try:
        yield
    finally:
        if old is None:
            del os.environ[compiled.ENV]
        else:
            os.environ[compiled.ENV] = old


def bench_vehicle(vehicle: str, out_dir: Path) -> dict[str, Any]:
    """Loop and whole run of the vehicle's scenario against its replay and gravity-off physics.

    Returns seconds (loop_s, run_s on the compiled path; *_reference_s on the reference
    path; replay_s; gravity_off_s), the ratios, the stages of the compiled loop, and whether
    the replay reproduced the run bit for bit.
    """
    from unimoto.harness.bench.bare import bare_step_seconds
    from unimoto.harness.bench.replay import mujoco_of, record_controls, replay_seconds
    from unimoto.harness.build import build
    from unimoto.harness.plants.cache import PlantCache
    from unimoto.harness.references.table import TabulatedReference
    from unimoto.harness.run import run

    scn = _scenario(_tree(VEHICLES[vehicle]), name=f"bench_{vehicle}")
    plants = PlantCache()
    compiled.warm()
    with _path("1"):
        run(scenario=scn, out_dir=out_dir, plants=plants)  # warm-up: imports, MJCF, caches
        # The fastest of REPEATS runs, as the replay is the fastest of its repeats.
        tries = [run(scenario=scn, out_dir=out_dir, plants=plants) for _ in range(REPEATS)]
        fast = min(tries, key=lambda o: float(o.metrics["timing"]["loop_s"]))
    with _path("0"):
        ref = run(scenario=scn, out_dir=out_dir, plants=plants)
    setup = build(scn, plants)
    dt = 1.0 / scn.controller.rate_hz
    n = int(round(scn.duration / dt))
    table = TabulatedReference(setup.reference, dt=dt, n_steps=n)  # type: ignore[arg-type]
    x0 = np.array(table.state(0.0), dtype=np.float64)
    for name, off in scn.initial_error.items():
        x0[setup.model.index(name)] += off
    u0 = np.asarray(table.input(0.0), dtype=np.float64)
    arrays = fast.arrays
    rec = record_controls(setup.plant, x0, u0, arrays.u[:-1], dt)
    same = bool(np.array_equal(setup.plant.state(), arrays.x[-1]))
    m, d = mujoco_of(setup.plant)
    replay_s, reached = replay_seconds(m, rec, repeats=REPEATS)
    setup.plant.reset(x0, u0)
    gravity_off_s = bare_step_seconds(m, d, scn.duration)
    fm, rm = fast.metrics, ref.metrics
    loop_s = float(fm["timing"]["loop_s"])
    run_s = min(float(o.metrics["wall_time_s"]) for o in tries)
    loop_ref, run_ref = float(rm["timing"]["loop_s"]), float(rm["wall_time_s"])
    return {
        "scenario": VEHICLES[vehicle],
        "status": fm["status"],
        "path": fm["path"],
        "compiled_parts": fm["compiled_parts"],
        "same_rmse_as_reference": fm["rmse"] == rm["rmse"],
        "replay_reproduces_run": same and reached,
        "loop_s": loop_s,
        "run_s": run_s,
        "loop_reference_s": loop_ref,
        "run_reference_s": run_ref,
        "replay_s": replay_s,
        "gravity_off_s": gravity_off_s,
        "loop_over_replay": loop_s / replay_s,
        "run_over_replay": run_s / replay_s,
        "loop_over_gravity_off": loop_s / gravity_off_s,
        "run_over_gravity_off": run_s / gravity_off_s,
        "loop_reference_over_replay": loop_ref / replay_s,
        "run_reference_over_replay": run_ref / replay_s,
        "stages_s": {k: float(v) for k, v in fm["timing"].items() if k != "loop_s"},
    }


def bench_sweep(out_dir: Path, *, cells: int = 16) -> dict[str, Any]:
    """A sweep of `cells` motorcycle runs: --jobs 2 compiled, --jobs 2 reference, --jobs 1
    compiled, each a fresh `unimoto sweep` process as a user runs it (imports, workers'
    start, MJCF compile and the kernels' cache load are part of what is timed), each the
    fastest of SWEEP_REPEATS interleaved repeats.

    A one-cell sweep (compiled, --jobs 1) beside them splits the jobs 1 time into what a
    sweep process pays once (start-up, first-use costs, exit: `sweep_once_s`) and per cell
    (`sweep_cell_s`). With once-cost S and cell time c, jobs 2 over jobs 1 is at most
    (S + n c) / (S + n c / 2) for n cells, `sweep_jobs2_bound`: what no pool can beat."""
    tree = _tree(VEHICLES["motorcycle"])
    tree["name"] = "bench_sweep"
    scn_path = out_dir / "bench_sweep.yaml"
    scn_path.write_text(yaml.safe_dump(tree))
    values = [f"{1.0 + 0.02 * k:.2f}" for k in range(cells)]
    times: dict[str, float] = {}
    tables: dict[str, str] = {}
    configs = (
        ("compiled_j2", 2, "1", values),
        ("reference_j2", 2, "0", values),
        ("compiled_j1", 1, "1", values),
        ("compiled_j1_one", 1, "1", values[:1]),
    )
    for _ in range(SWEEP_REPEATS):  # interleaved, each figure the fastest of its repeats
        for label, jobs, flag, vals in configs:
            sweep_out = out_dir / f"sweep_{label}"
            t0 = time.perf_counter()
            proc = _cli(
                ["sweep", str(scn_path), "--grid", "plant.mass_scale=" + ",".join(vals),
                 "--jobs", str(jobs), "--out", str(sweep_out)],
                {compiled.ENV: flag},
            )  # fmt: skip
            times[label] = min(times.get(label, math.inf), time.perf_counter() - t0)
            if proc.returncode != 0:
                raise RuntimeError(f"sweep {label} failed: {proc.stderr.strip()[-300:]}")
            tables[label] = (sweep_out / "sweep_bench_sweep.csv").read_text()
    cell = (times["compiled_j1"] - times["compiled_j1_one"]) / max(cells - 1, 1)
    once = times["compiled_j1_one"] - cell
    return {
        "sweep_once_s": once,
        "sweep_cell_s": cell,
        "sweep_jobs2_bound": (once + cells * cell) / (once + cells * cell / 2.0),
        "sweep_cells": cells,
        "sweep_compiled_j2_s": times["compiled_j2"],
        "sweep_reference_j2_s": times["reference_j2"],
        "sweep_compiled_j1_s": times["compiled_j1"],
        "sweep_compiled_over_reference": times["reference_j2"] / times["compiled_j2"],
        "sweep_jobs2_over_jobs1": times["compiled_j1"] / times["compiled_j2"],
        "sweep_runs_per_minute_compiled_j2": 60.0 * cells / times["compiled_j2"],
        "sweep_runs_per_minute_reference_j2": 60.0 * cells / times["reference_j2"],
        "sweep_same_table_jobs": tables["compiled_j1"] == tables["compiled_j2"],
    }


def _cli(args: list[str], env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "unimoto", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "CI": "true", **(env or {})},
        timeout=1800,
    )


def bench_memory(out_dir: Path) -> dict[str, float]:
    """Peak resident memory [MB] of a 60 s motorcycle run in a fresh child process."""
    tree = _tree(VEHICLES["motorcycle"])
    tree["duration"] = 60.0
    tree["name"] = "bench_motorcycle_60s"
    scn_path = out_dir / "bench_motorcycle_60s.yaml"
    scn_path.write_text(yaml.safe_dump(tree))
    # The peak of the child's own memory: VmHWM (Linux), which exec starts afresh. ru_maxrss
    # is kept across exec, so a child forked from this (large) process would report the
    # parent's size at the fork (the 411-589 MB seen inside earlier full benches).
    code = (
        "import resource, sys; from unimoto.harness.cli import main; rc = main(sys.argv[1:]); "
        "hwm = [ln.split()[1] for ln in open('/proc/self/status') if ln.startswith('VmHWM')] "
        "if sys.platform == 'linux' else []; "
        "print('MAXRSS_KB', hwm[0] if hwm else "
        "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, "run", str(scn_path), "--out", str(out_dir)],
        capture_output=True,
        text=True,
        env={**os.environ, "CI": "true"},
        timeout=600,
    )
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("MAXRSS_KB")]
    if not line:
        raise RuntimeError(f"memory run failed: {proc.stderr.strip()[-300:]}")
    return {"peak_rss_mb": int(line[0].split()[1]) / 1024.0, "memory_run_exit": proc.returncode}


def bench_warm_start() -> dict[str, float]:
    """Seconds a fresh process spends on the compiled path before the 30 s motorcycle lane
    change's loop can start, with a warm disk cache: `compiled.apply` of its built setup
    (numba's import, the cache test, loading the kernels the run calls), the harness
    imported and the setup built beforehand."""
    compiled.warm()  # the cache is warm from here on
    for group in compiled.GROUPS:
        compiled.load(group)
    code = (
        "import time; import unimoto.harness.run; from unimoto.harness import compiled, shipped; "
        "from unimoto.harness.build import build; from unimoto.harness.scenario import load_named; "
        f"setup = build(load_named('{VEHICLES['motorcycle']}'), None); "
        "t = time.perf_counter(); compiled.apply(setup); print('WARM_S', time.perf_counter() - t)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("WARM_S")]
    if not line:
        raise RuntimeError(f"warm start failed: {proc.stderr.strip()[-300:]}")
    return {"warm_start_s": float(line[0].split()[1])}
