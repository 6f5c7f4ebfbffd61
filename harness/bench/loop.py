"""Benchmarks of whole runs, measured side by side in one process (or its children).

- loop and run against the run's physics: the 30 s motorcycle lane change and the 40 s
  unicycle circle, on the compiled backend and on the interpreted one (the same kernels
  run as written), against (a) the replay of the run's own recorded controls with gravity
  on (replay.py: the physics the run needs) and (b) gravity-off stepping of the same model
  for the same simulated time (bare.py: contact-free physics, reported as such);
- the per-step dispatch of the fused loop: one call of the compiled step through numba's
  dispatcher (which types every argument, the step's NamedTuple records, at each call)
  against the compiled overload's entry point that the loop calls (models/kernel.py
  `Entry.caller`);
- the cold start, each in a child process with a fresh cache folder (NUMBA_CACHE_DIR and
  XDG_CACHE_HOME in a new temporary folder), as a new user meets it: the first result of
  `unimoto run` on the default backend auto, and of `--backend compiled` (the compile);
  where the time goes; then the warm start (a fresh process, that warm cache);
- sweeps of 16 cells: --jobs 2 compiled against interpreted, and --jobs 2 against --jobs 1
  (when the sweep command takes the kernels' --backend);
- the peak resident memory of a 60 s motorcycle run (a fresh child process).

The compiled run and the replay are each timed REPEATS times, each sweep SWEEP_REPEATS
times, and the fastest kept.
Figures are ratios of times taken in the same run of the benchmark, so they mean
something on a shared, noisy machine; absolute seconds are printed for context.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from unimoto.harness import shipped
from unimoto.harness.scenario import Scenario, validate

# Timed repeats of the compiled run and of the replay; each figure is the fastest (timeit's
# rule: a shared machine only adds time).
REPEATS = 3
# Repeats of each sweep (a fresh process of 8-20 s each).
SWEEP_REPEATS = 2
# Calls of the compiled step per way of calling it (bench_dispatch).
DISPATCH_CALLS = 3000

# The shipped scenarios the issue names: what users run.
VEHICLES = {"motorcycle": "motorcycle_lane_change", "unicycle": "unicycle_circle"}

# The background compile a cold run on the auto backend starts (harness/pipeline/warm.py).
WARM_MODULE = "unimoto.harness.pipeline.warm"
# models/kernel.py's progress line when a compile (or a cache load) took over a second.
_DONE_LINE = re.compile(r"unimoto: (compiled|loaded) (\S+) in ([0-9.]+) s")


def _tree(name: str) -> dict[str, Any]:
    tree = yaml.safe_load(shipped.scenarios_dir().joinpath(f"{name}.yaml").read_text())
    assert isinstance(tree, dict)
    return tree


def _scenario(tree: dict[str, Any], **changes: Any) -> Scenario:
    t = yaml.safe_load(yaml.safe_dump(tree))
    t.update(changes)
    return validate(t, source="<bench>")


def bench_vehicle(vehicle: str, out_dir: Path) -> dict[str, Any]:
    """Loop and whole run of the vehicle's scenario against its replay and gravity-off physics.

    Returns seconds (loop_s, run_s on the compiled backend; *_interpreted_s on the
    interpreted one; replay_s; gravity_off_s), the ratios, the stages of the compiled loop,
    whether both backends gave the same figures and whether the replay reproduced the run
    bit for bit.
    """
    from unimoto.harness.bench.bare import bare_step_seconds
    from unimoto.harness.bench.replay import mujoco_of, record_controls, replay_seconds
    from unimoto.harness.build import build
    from unimoto.harness.plants.cache import PlantCache
    from unimoto.harness.references.table import TabulatedReference
    from unimoto.harness.run import run

    scn = _scenario(_tree(VEHICLES[vehicle]), name=f"bench_{vehicle}")
    plants = PlantCache()

    def once(backend: str) -> Any:
        return run(scenario=scn, out_dir=out_dir, plants=plants, backend=backend)  # type: ignore[arg-type]

    once("compiled")  # warm-up: imports, MJCF, caches, the compiled step loaded
    # The fastest of REPEATS runs, as the replay is the fastest of its repeats.
    tries = [once("compiled") for _ in range(REPEATS)]
    fast = min(tries, key=lambda o: float(o.metrics["timing"]["loop_s"]))
    ref = once("interpreted")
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
    loop_int, run_int = float(rm["timing"]["loop_s"]), float(rm["wall_time_s"])
    return {
        "scenario": VEHICLES[vehicle],
        "status": fm["status"],
        "backend": fm["backend"],
        "pipeline": fm["pipeline"],
        "interpreted_backend": rm["backend"],
        "same_rmse_both_backends": fm["rmse"] == rm["rmse"],
        "same_x_both_backends": bool(np.array_equal(arrays.x, ref.arrays.x)),
        "replay_reproduces_run": same and reached,
        "steps": n,
        "loop_s": loop_s,
        "run_s": run_s,
        "loop_interpreted_s": loop_int,
        "run_interpreted_s": run_int,
        "replay_s": replay_s,
        "gravity_off_s": gravity_off_s,
        "loop_over_replay": loop_s / replay_s,
        "run_over_replay": run_s / replay_s,
        "loop_over_gravity_off": loop_s / gravity_off_s,
        "run_over_gravity_off": run_s / gravity_off_s,
        "loop_interpreted_over_replay": loop_int / replay_s,
        "run_interpreted_over_replay": run_int / replay_s,
        "interpreted_over_compiled_loop": loop_int / loop_s,
        "stages_s": {k: float(v) for k, v in fm["timing"].items() if k != "loop_s"},
    }


def bench_dispatch(vehicle: str, *, calls: int = DISPATCH_CALLS) -> dict[str, float]:
    """Microseconds per call of the vehicle's compiled step, two ways, interleaved: numba's
    dispatcher (`STEP.run("compiled")`: it types every argument at every call) and the
    overload's entry point (`STEP.caller`, what the fused loop calls once a block of
    steps). The step is called as the last sample (sample and check only), so the call's
    own cost is most of it; the difference is what typing the arguments costs a call.
    `loop_saved_s`: that difference times the loop's calls (blocks) of the run."""
    from unimoto.harness.build import build
    from unimoto.harness.loop import _Loop
    from unimoto.harness.pipeline.step import STEP

    scn = _scenario(_tree(VEHICLES[vehicle]), name=f"bench_{vehicle}")
    loop = _Loop(scn, build(scn), "compiled", None)
    loop.start()
    args = loop.step_args(loop.n_steps)
    typed = STEP.caller("compiled", *args)
    dispatched = STEP.run("compiled")
    assert dispatched(*args) == typed(*args)
    best = {"dispatcher": math.inf, "entry_point": math.inf}
    for _ in range(5):  # interleaved, the fastest block of each
        for label, fn in (("dispatcher", dispatched), ("entry_point", typed)):
            t0 = time.perf_counter()
            for _ in range(calls):
                fn(*args)
            best[label] = min(best[label], (time.perf_counter() - t0) / calls)
    d_us, e_us = best["dispatcher"] * 1e6, best["entry_point"] * 1e6
    return {
        "dispatcher_us": d_us,
        "entry_point_us": e_us,
        "dispatcher_over_entry_point": d_us / e_us,
        "loop_saved_s": (d_us - e_us) * 1e-6 * math.ceil((loop.n_steps + 1) / loop.block_steps),
    }


def sweep_takes_backend() -> bool:
    """Whether `unimoto sweep` takes the kernels' --backend (compiled, interpreted)."""
    from unimoto.harness.cli import make_parser

    sub = next(a for a in make_parser()._actions if a.dest == "command")
    sweep = sub.choices["sweep"]  # type: ignore[index]
    option = next((a for a in sweep._actions if "--backend" in a.option_strings), None)
    return option is not None and "compiled" in (option.choices or ())


def bench_sweep(out_dir: Path, *, cells: int = 16) -> dict[str, Any]:
    """A sweep of `cells` motorcycle runs: --jobs 2 compiled, --jobs 2 interpreted, --jobs 1
    compiled, each a fresh `unimoto sweep` process as a user runs it (imports, workers'
    start, MJCF compile and the kernels' cache load are part of what is timed), each the
    fastest of SWEEP_REPEATS interleaved repeats. Empty when the sweep command does not take
    the kernels' --backend.

    A one-cell sweep (compiled, --jobs 1) beside them splits the jobs 1 time into what a
    sweep process pays once (start-up, first-use costs, exit: `sweep_once_s`) and per cell
    (`sweep_cell_s`). With once-cost S and cell time c, jobs 2 over jobs 1 is at most
    (S + n c) / (S + n c / 2) for n cells, `sweep_jobs2_bound`: what no pool can beat."""
    if not sweep_takes_backend():
        return {}
    tree = _tree(VEHICLES["motorcycle"])
    tree["name"] = "bench_sweep"
    scn_path = out_dir / "bench_sweep.yaml"
    scn_path.write_text(yaml.safe_dump(tree))
    values = [f"{1.0 + 0.02 * k:.2f}" for k in range(cells)]
    times: dict[str, float] = {}
    tables: dict[str, str] = {}
    configs = (
        ("compiled_j2", 2, "compiled", values),
        ("interpreted_j2", 2, "interpreted", values),
        ("compiled_j1", 1, "compiled", values),
        ("compiled_j1_one", 1, "compiled", values[:1]),
    )
    for _ in range(SWEEP_REPEATS):  # interleaved, each figure the fastest of its repeats
        for label, jobs, backend, vals in configs:
            sweep_out = out_dir / f"sweep_{label}"
            t0 = time.perf_counter()
            proc = _cli(
                ["sweep", str(scn_path), "--grid", "plant.mass_scale=" + ",".join(vals),
                 "--jobs", str(jobs), "--backend", backend, "--out", str(sweep_out)],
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
        "sweep_interpreted_j2_s": times["interpreted_j2"],
        "sweep_compiled_j1_s": times["compiled_j1"],
        "sweep_compiled_over_interpreted": times["interpreted_j2"] / times["compiled_j2"],
        "sweep_jobs2_over_jobs1": times["compiled_j1"] / times["compiled_j2"],
        "sweep_runs_per_minute_compiled_j2": 60.0 * cells / times["compiled_j2"],
        "sweep_runs_per_minute_interpreted_j2": 60.0 * cells / times["interpreted_j2"],
        "sweep_same_table_jobs": tables["compiled_j1"] == tables["compiled_j2"],
    }


def _cli(
    args: list[str], env: dict[str, str] | None = None, timeout: float = 1800
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "unimoto", *args],
        capture_output=True,
        text=True,
        env={**os.environ, "CI": "true", **(env or {})},
        timeout=timeout,
    )


def bench_memory(out_dir: Path) -> dict[str, float]:
    """Peak resident memory [MB] of a 60 s motorcycle run in a fresh child process, on the
    compiled backend (its step loaded from the warm disk cache)."""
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
        [
            sys.executable,
            "-c",
            code,
            "run",
            str(scn_path),
            "--out",
            str(out_dir),
            "--backend",
            "compiled",
        ],  # fmt: skip
        capture_output=True,
        text=True,
        env={**os.environ, "CI": "true"},
        timeout=600,
    )
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("MAXRSS_KB")]
    if not line:
        raise RuntimeError(f"memory run failed: {proc.stderr.strip()[-300:]}")
    return {"peak_rss_mb": int(line[0].split()[1]) / 1024.0, "memory_run_exit": proc.returncode}


def _fresh_cache(tmp: Path) -> dict[str, str]:
    """The environment of a child with a cache folder of its own, empty (the numba cache
    and the user cache folder both in `tmp`)."""
    return {"NUMBA_CACHE_DIR": str(tmp / "numba"), "XDG_CACHE_HOME": str(tmp / "xdg")}


def _warm_processes(cache: str) -> list[int]:
    """The ids of the background compile processes (harness/pipeline/warm.py) that fill
    the cache folder `cache`: only those a run of this bench started."""
    mark = f"NUMBA_CACHE_DIR={cache}".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes()
            if WARM_MODULE.encode() not in cmd:
                continue
            if mark in (entry / "environ").read_bytes().split(b"\0"):
                pids.append(int(entry.name))
        except OSError:  # gone, or not ours
            continue
    return pids


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def _stop_warm(cache: str, timeout: float = 10.0) -> int:
    """Kill the background compiles filling `cache` (each by its id) and wait until they
    are gone, so that they take no CPU from what is measured next; how many there were."""
    pids = _warm_processes(cache)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    end = time.monotonic() + timeout
    while any(not _gone(p) for p in pids) and time.monotonic() < end:
        time.sleep(0.05)
    return len(pids)


def _first_result(name: str, backend: str, env: dict[str, str], out: Path) -> dict[str, Any]:
    """`unimoto run name --backend backend` in a child process: the wall time to its exit
    (its first result written), and where the time went: the run's own wall time (build,
    loop, outputs; from its metrics), the loop, the recording, the compiles and cache loads
    its progress lines name, and the rest (the process's start, the imports, the exit)."""
    t0 = time.perf_counter()
    proc = _cli(["run", name, "--backend", backend, "--out", str(out)], env, timeout=1800)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"cold run {name} failed: {proc.stderr.strip()[-300:]}")
    m = json.loads((out / f"{name}.json").read_text())
    compiles = {g[1]: float(g[2]) for g in _DONE_LINE.findall(proc.stderr) if g[0] == "compiled"}
    timing = m["timing"]
    run_s, loop_s = float(m["wall_time_s"]), float(timing["loop_s"])
    rec_s = float(timing.get("recording_s", 0.0))
    compile_s = sum(compiles.values())
    return {
        "wall_s": wall,
        "backend": m["backend"],
        "status": m["status"],
        "startup_imports_exit_s": wall - run_s,
        "build_s": run_s - loop_s - rec_s - compile_s,
        "compile_s": compile_s,
        "loop_s": loop_s,
        "outputs_s": rec_s,
        "compiled": compiles,
    }


def bench_cold_start(
    out_dir: Path, vehicles: tuple[str, ...] = ("unicycle", "motorcycle")
) -> dict[str, Any]:
    """The first result in a fresh cache, each vehicle's scenario in its own fresh folder:

    - auto: `unimoto run NAME` on the default backend (interpreted, while the background
      process it starts compiles; that process is killed as soon as the run has exited);
    - compiled: `unimoto run NAME --backend compiled` in another fresh folder (it compiles
      what the run uses, the compile time), then the same again in that folder, warm, and
      an auto run there (which must take the compiled backend).

    Returns {vehicle: {"auto": ..., "compiled": ..., "compiled_warm": ..., "auto_warm":
    ... (each `_first_result`'s), "warm_processes_killed"}} and "cache_of_motorcycle" (the
    warm folder, for bench_warm_start)."""
    res: dict[str, Any] = {}
    for vehicle in vehicles:
        name = VEHICLES[vehicle]
        r: dict[str, Any] = {}
        with tempfile.TemporaryDirectory(prefix="unimoto-cold-", dir=out_dir) as tmp:
            env = _fresh_cache(Path(tmp))
            try:
                r["auto"] = _first_result(name, "auto", env, out_dir / f"cold_{vehicle}")
            finally:
                r["warm_processes_killed"] = _stop_warm(env["NUMBA_CACHE_DIR"])
        warm_dir = Path(tempfile.mkdtemp(prefix="unimoto-warm-", dir=out_dir))
        env = _fresh_cache(warm_dir)
        r["compiled"] = _first_result(name, "compiled", env, out_dir / f"cold_{vehicle}")
        r["compiled_warm"] = _first_result(name, "compiled", env, out_dir / f"cold_{vehicle}")
        try:
            r["auto_warm"] = _first_result(name, "auto", env, out_dir / f"cold_{vehicle}")
        finally:
            _stop_warm(env["NUMBA_CACHE_DIR"])
        r["cache"] = str(warm_dir)
        res[vehicle] = r
    return res


def bench_warm_start(cache: Path | None = None) -> dict[str, float]:
    """Seconds a fresh process with a warm disk cache spends before the 30 s motorcycle lane
    change's loop can start on the compiled backend, beyond building the run: the imports
    (`unimoto.harness.run`: numba, mujoco, scipy and the package) and `STEP.load` of the
    run's compiled step (harness/pipeline/step.py), which must find it. cache: a folder
    that bench_cold_start filled (both variables pointed at it), else this process's own
    cache, filled first."""
    env: dict[str, str] = {}
    if cache is not None:
        env = _fresh_cache(cache)
    else:
        from unimoto.harness.build import build
        from unimoto.harness.loop import _Loop
        from unimoto.harness.pipeline.step import STEP

        scn = _scenario(_tree(VEHICLES["motorcycle"]))
        loop = _Loop(scn, build(scn), "compiled", None)
        loop.start()
        STEP.compile(*loop.step_args())  # the cache is warm from here on
    code = (
        "import time; t0 = time.perf_counter(); import unimoto.harness.run; "
        "t1 = time.perf_counter(); "
        "from unimoto.harness.build import build; from unimoto.harness.loop import _Loop; "
        "from unimoto.harness.pipeline.step import STEP; "
        "from unimoto.harness.scenario import load_named; "
        f"scn = load_named('{VEHICLES['motorcycle']}'); "
        "loop = _Loop(scn, build(scn), 'compiled', None); loop.start(); "
        "t2 = time.perf_counter(); ok = STEP.load(*loop.step_args()); t3 = time.perf_counter(); "
        "print('WARM', t1 - t0, t3 - t2, int(ok))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, **env},
    )
    line = [ln for ln in proc.stdout.splitlines() if ln.startswith("WARM")]
    if not line:
        raise RuntimeError(f"warm start failed: {proc.stderr.strip()[-300:]}")
    _, imports, load, ok = line[0].split()
    if ok != "1":
        raise RuntimeError("warm start: the compiled step was not in the warm cache")
    return {
        "warm_start_s": float(imports) + float(load),
        "warm_imports_s": float(imports),
        "warm_step_load_s": float(load),
    }
