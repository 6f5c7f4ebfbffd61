"""Benchmarks of the whole loop, measured side by side in one process (or its children).

- loop vs physics: a 30 s motorcycle run (H-infinity control at 100 Hz, H-infinity
  Kalman filter, 1 kHz physics, recording on) against bare MuJoCo stepping of the
  same model for the same simulated time; the same run with `controller.solver: scipy`;
- the recording's share of the run's wall time;
- a sweep of 8 cells with 2 jobs against 1 job;
- the peak resident memory of a 60 s motorcycle run (a child process).

Figures are ratios of times taken in the same run of the benchmark, so they mean
something on a shared, noisy machine; absolute seconds are printed for context.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from unimoto.harness import shipped
from unimoto.harness.scenario import Scenario, validate

# The benchmark runs the shipped lane-change scenario (H-infinity control on the
# H-infinity Kalman filter), so its figures describe what users run.
MOTO_BENCH: dict[str, Any] = {
    **yaml.safe_load(shipped.scenarios_dir().joinpath("motorcycle_lane_change.yaml").read_text()),
    "name": "bench_motorcycle",
}


def _scenario(tree: dict[str, Any], **changes: Any) -> Scenario:
    t = yaml.safe_load(yaml.safe_dump(tree))
    for dotted, value in changes.items():
        node = t
        *parents, leaf = dotted.split("__")
        for p in parents:
            node = node[p]
        node[leaf] = value
    return validate(t, source="<bench>")


def bench_run(out_dir: Path) -> dict[str, float]:
    """Loop vs bare physics, the scipy solver beside it, and the recording's share."""
    from unimoto.harness.bench.bare import bare_step_seconds
    from unimoto.harness.build import build_plant
    from unimoto.harness.plants.cache import PlantCache
    from unimoto.harness.run import run

    fast = _scenario(MOTO_BENCH)
    scipy_scn = _scenario(MOTO_BENCH, name="bench_motorcycle_scipy", controller__solver="scipy")
    plants = PlantCache()
    run(scenario=fast, out_dir=out_dir, plants=plants)  # warm-up: imports, MJCF compile
    res_fast = run(scenario=fast, out_dir=out_dir, plants=plants).metrics
    res_scipy = run(scenario=scipy_scn, out_dir=out_dir, plants=plants).metrics
    plant = build_plant(fast, plants)  # the plant of the runs above
    plant.reset(*_initial(fast))
    bare = bare_step_seconds(plant.mjmodel, plant.mjdata, fast.duration)  # type: ignore[attr-defined]
    wall_fast = float(res_fast["wall_time_s"])
    wall_scipy = float(res_scipy["wall_time_s"])
    rec = float(res_fast["timing"]["recording_s"])
    return {
        "status_fast": res_fast["status"] == "ok",
        "bare_mujoco_s": bare,
        "run_fast_s": wall_fast,
        "run_scipy_s": wall_scipy,
        "run_over_bare": wall_fast / bare,
        "run_scipy_over_bare": wall_scipy / bare,
        "recording_s": rec,
        "recording_share": rec / wall_fast,
    }


def _initial(scn: Scenario) -> tuple[Any, Any]:
    from unimoto.harness.build import build

    setup = build(scn)
    return setup.reference.state(0.0), setup.reference.input(0.0)


def bench_sweep(out_dir: Path, *, cells: int = 8) -> dict[str, Any]:
    """The same sweep of `cells` motorcycle runs with --jobs 1 and --jobs 2.

    Each is a fresh `unimoto sweep` process, as a user runs it: imports, the
    workers' start and the MJCF compile are part of what is timed.
    """
    tree = yaml.safe_load(yaml.safe_dump(MOTO_BENCH))
    tree["name"] = "bench_sweep"
    scn_path = out_dir / "bench_sweep.yaml"
    scn_path.write_text(yaml.safe_dump(tree))
    grid = "plant.mass_scale=" + ",".join(f"{1.0 + 0.1 * k:.1f}" for k in range(cells))
    times: dict[int, float] = {}
    tables: dict[int, str] = {}
    for jobs in (1, 2):
        sweep_out = out_dir / f"sweep_j{jobs}"
        t0 = time.perf_counter()
        proc = _cli(
            ["sweep", str(scn_path), "--grid", grid, "--jobs", str(jobs), "--out", str(sweep_out)]
        )
        times[jobs] = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"sweep --jobs {jobs} failed: {proc.stderr.strip()[-300:]}")
        tables[jobs] = (sweep_out / "sweep_bench_sweep.csv").read_text()
    return {
        "sweep_cells": cells,
        "sweep_jobs1_s": times[1],
        "sweep_jobs2_s": times[2],
        "sweep_speedup": times[1] / times[2],
        "sweep_same_table": tables[1] == tables[2],
    }


def _cli(args: list[str]) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "CI": "true"}
    return subprocess.run(
        [sys.executable, "-m", "unimoto", *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=1800,
    )


def bench_memory(out_dir: Path) -> dict[str, float]:
    """Peak resident memory [MB] of a 60 s motorcycle run in a fresh child process."""
    tree = yaml.safe_load(yaml.safe_dump(MOTO_BENCH))
    tree["duration"] = 60.0
    tree["name"] = "bench_motorcycle_60s"
    scn_path = out_dir / "bench_motorcycle_60s.yaml"
    scn_path.write_text(yaml.safe_dump(tree))
    code = (
        "import resource, sys; from unimoto.harness.cli import main; rc = main(sys.argv[1:]); "
        "print('MAXRSS_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss); sys.exit(rc)"
    )
    env = {**os.environ, "CI": "true"}
    proc = subprocess.run(
        [sys.executable, "-c", code, "run", str(scn_path), "--out", str(out_dir)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("MAXRSS_KB")]
    if not line:
        raise RuntimeError(f"memory run failed: {proc.stderr.strip()[-300:]}")
    return {"peak_rss_mb": int(line[0].split()[1]) / 1024.0, "memory_run_exit": proc.returncode}
