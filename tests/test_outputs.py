"""What a run leaves on disk: exact time, concurrent writers, kill -9 leftovers, refusals
that name the file, and how fast a signal stops a run (the README's command-line section)."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import COMPILE, cli, rrd_verify
from unimoto.harness.build import build
from unimoto.harness.loop import simulate
from unimoto.harness.output.arrays import load_arrays
from unimoto.harness.output.recording_read import read_text
from unimoto.harness.scenario import load

SHORT = """\
name: {name}
vehicle: {vehicle}
duration: {duration}
seed: 1
plant: {{kind: {plant}, timestep: {timestep}}}
reference: {{path: {path}, speed: {speed}}}
initial_error: {{x: 0.1}}
controller: {{kind: {ctrl}, rate_hz: {rate}, r: {r}, rho: 10.0, q: {q}}}
disturbance: {{input_noise_std: [0.01, 0.01]}}
"""
UNICYCLE = {
    "vehicle": "unicycle",
    "path": "circle",
    "speed": "1.0",
    "r": "0.1",
    "q": "[10, 10, 10]",
}
MOTORCYCLE = {
    "vehicle": "motorcycle",
    "path": "lane_change",
    "speed": "5.0",
    "r": "1.0",
    "q": "[3, 3, 10, 10, 1, 1, 1]",
}


def scenario_file(tmp_path: Path, **keys: str) -> Path:
    fields = {"name": "victim", "duration": "2.0", "plant": "model", "timestep": "0.001"}
    fields |= {"rate": "100", "ctrl": "hinf", **UNICYCLE, **keys}
    path = tmp_path / f"{fields['name']}.yaml"
    text = SHORT.format(**fields)
    if fields["ctrl"] == "none":  # r, rho and q are keys of the H-infinity controller only
        text = text.replace(f", r: {fields['r']}, rho: 10.0, q: {fields['q']}", "")
    path.write_text(text)
    return path


# --- time is exact ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("vehicle", "plant", "rate", "timestep", "duration"),
    [
        (UNICYCLE, "model", "100", "0.001", "2.0"),
        (UNICYCLE, "model", "250", "0.001", "2.0"),
        (UNICYCLE, "model", "40", "0.005", "2.0"),
        (UNICYCLE, "model", "1", "0.001", "3.0"),
        (UNICYCLE, "mujoco", "125", "0.002", "2.0"),
        (UNICYCLE, "mujoco", "200", "0.005", "1.0"),
        (MOTORCYCLE, "mujoco", "50", "0.001", "1.0"),
        (MOTORCYCLE, "model", "500", "0.002", "1.0"),
    ],
)
def test_the_plant_simulates_exactly_the_duration(
    tmp_path: Path, vehicle: dict, plant: str, rate: str, timestep: str, duration: str
) -> None:
    scn = load(
        scenario_file(
            tmp_path, plant=plant, rate=rate, timestep=timestep, duration=duration, **vehicle
        )
    )
    setup = build(scn)
    result = simulate(scn, setup, backend="interpreted")  # the same kernels, no compile
    assert result.status == "ok", result.message
    # To float rounding: far inside one physics step.
    assert abs(setup.plant.time - float(duration)) < 1e-6 * float(timestep)
    assert result.arrays.t[-1] == pytest.approx(float(duration), abs=1e-12)
    assert len(result.arrays.t) == round(float(duration) * float(rate)) + 1


# --- the H-infinity KF's theta, refused with the file and the field ------------------


def test_theta_too_large_is_refused_naming_file_and_field(tmp_path: Path) -> None:
    scn = tmp_path / "hk.yaml"
    scn.write_text(
        "vehicle: unicycle\nduration: 1.0\nplant: {kind: model}\n"
        "estimator: {kind: hinf, theta: 1000}\n"
    )
    res = cli("run", str(scn), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert lines[0].startswith(f"unimoto: error: {scn}: estimator.theta: "), lines[0]
    assert "theta=1000 is too large" in lines[0] and "P^-^-1" not in lines[0]
    assert not (tmp_path / "out").exists()


# --- concurrent runs of one name into one folder ------------------------------------


def _write_run(path: str, seed: int, out: str, barrier: object) -> None:
    from unimoto.harness.run import run

    scn = load(path, [f"seed={seed}"])
    barrier.wait()  # type: ignore[attr-defined]
    run(scenario=scn, out_dir=Path(out))


def test_twenty_pairs_of_parallel_runs_of_one_name_leave_valid_files(tmp_path: Path) -> None:
    """Both runs of a pair write NAME.{rrd,npz,json} into one folder at the same moment:
    each file ends whole (the last rename wins), no temporary file is left."""
    from unimoto.harness.run import run

    path = scenario_file(tmp_path, duration="1.0")
    # The writers come from a fork server that imported what a run imports (a first run
    # here shows what that is), so that each starts in a fraction of a second.
    before = set(sys.modules)
    run(scenario=load(path), out_dir=tmp_path / "warm")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(sorted(set(sys.modules) - before) + ["unimoto.harness.run"])
    for pair in range(20):
        out = tmp_path / f"out{pair}"
        barrier = ctx.Barrier(2)
        procs = [
            ctx.Process(target=_write_run, args=(str(path), seed, str(out), barrier))
            for seed in (2 * pair, 2 * pair + 1)
        ]
        for p in procs:
            p.start()
        for p in procs:
            p.join(timeout=120)
        assert [p.exitcode for p in procs] == [0, 0], f"pair {pair}"
        assert sorted(f.name for f in out.iterdir()) == [
            "victim.json",
            "victim.npz",
            "victim.rrd",
        ]
        m = json.loads((out / "victim.json").read_text())
        assert m["status"] == "ok" and m["seed"] in (2 * pair, 2 * pair + 1)
        assert len(load_arrays(out / "victim.npz").t) == 101
        res = rrd_verify(out / "victim.rrd")
        assert res.returncode == 0, f"pair {pair}: {res.stderr}"


# --- kill -9 during the write -------------------------------------------------------


def _consistent(out: Path) -> None:
    """A .json on disk means its .rrd and .npz are whole, and of the same run."""
    m = json.loads((out / "victim.json").read_text())
    assert rrd_verify(out / "victim.rrd").returncode == 0
    stored = json.loads(read_text(out / "victim.rrd", "/docs/metrics"))
    assert stored["seed"] == m["seed"]
    a = load_arrays(out / "victim.npz")
    assert float(np.max(np.abs(a.x[:, 0] - a.x_ref[:, 0]))) == m["max_abs_error"]["x"]


def test_kill_9_while_writing_leaves_a_json_only_with_whole_files(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, duration="10.0")
    out = tmp_path / "out"
    first = cli("run", str(path), "--out", str(out), "--set", "seed=100", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    env = {**os.environ, "CI": "true"}
    killed_parts = 0
    for attempt, delay in enumerate((0.0, 0.002, 0.01, 0.03, 0.08)):
        proc = subprocess.Popen(
            [sys.executable, "-m", "unimoto", "run", str(path), "--out", str(out)]
            + ["--set", f"seed={attempt}"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        # Wait for the write phase: this process's first temporary file.
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if any(f".{proc.pid}-" in p.name for p in out.iterdir()):
                break
            time.sleep(0.0005)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        killed_parts += sum(1 for p in out.iterdir() if p.name.endswith(".part"))
        if (out / "victim.json").exists():
            _consistent(out)
    # A later run of the name removes the leftovers of the killed ones and writes whole files.
    other = out / f".other.rrd.{os.getpid()}-0123abcd.part"  # not its name: kept
    other.write_text("x")
    last = cli("run", str(path), "--out", str(out), "--set", "seed=7", cwd=tmp_path)
    assert last.returncode == 0, last.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        other.name,
        "victim.json",
        "victim.npz",
        "victim.rrd",
    ]
    _consistent(out)
    assert killed_parts > 0  # the kills did land inside the write


def test_a_run_removes_only_its_own_stale_temporary_files(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, duration="0.5")
    out = tmp_path / "out"
    out.mkdir()
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()  # its process id no longer runs
    dead, live = gone.pid, os.getpid()
    stale = [out / f".victim.{s}.{dead}-00c0ffee.part" for s in ("rrd", "npz", "json")]
    kept = [
        out / f".victim.rrd.{live}-0badf00d.part",  # a writer still at work
        out / f".victim2.rrd.{dead}-00c0ffee.part",  # another run's name
        out / f".victim.json.json.{dead}-00c0ffee.part",  # the name victim.json
        out / "notes.part",
    ]
    for p in stale + kept:
        p.write_text("left over")
    res = cli("run", str(path), "--out", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert not any(p.exists() for p in stale)
    assert all(p.exists() for p in kept)


# --- a signal stops a run within a fraction of a second -----------------------------


@COMPILE
@pytest.mark.parametrize("plant", ["model", "mujoco"])
def test_a_stop_ends_the_slowest_control_step_quickly(tmp_path: Path, plant: str) -> None:
    """1 Hz at 1 ms: 1000 physics steps per control step, the most allowed (no feedback:
    at 1 Hz the H-infinity loop would leave the path, and a motorcycle falls). The flag is
    what the SIGINT/SIGTERM handler sets (test_cli.py sends the signal itself); it is set
    once the loop is under way, and the loop must return within half a second."""
    import threading

    from unimoto.harness.loop import LoopResult, StopFlag

    scn = load(scenario_file(tmp_path, duration="3600.0", rate="1", ctrl="none", plant=plant))
    setup = build(scn)
    stop = StopFlag()
    done: list[LoopResult] = []
    worker = threading.Thread(target=lambda: done.append(simulate(scn, setup, stop=stop)))
    worker.start()
    deadline = time.monotonic() + 120
    while setup.plant.time < 2.0 and worker.is_alive() and time.monotonic() < deadline:
        time.sleep(0.001)
    t0 = time.monotonic()
    stop.signum = signal.SIGTERM
    worker.join(timeout=60)
    stopped = time.monotonic() - t0
    assert done and done[0].status == "interrupted", done and done[0].message
    assert stopped < 0.5, stopped
