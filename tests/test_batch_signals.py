"""SIGTERM to `suite --jobs 2` and `sweep --jobs 2`: exit 143, no worker outlives the
command, and the files of the runs that finished stay whole."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

# The paper's model as plant: 0.5 s finish at once, 600 s take about a minute (and are
# stopped long before).
SCENARIO = """\
vehicle: unicycle
duration: {duration}
seed: 0
plant: {{kind: model, timestep: 0.001}}
reference: {{path: circle, speed: 1.0}}
initial_error: {{x: 0.05, y: -0.05, theta: 0.02}}
controller: {{kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}}
"""


def children(pid: int) -> set[int]:
    """The live processes whose parent is `pid`."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.add(int(stat.parent.name))
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_for(cond: object, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():  # type: ignore[operator]
            return True
        time.sleep(0.1)
    return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("command", ["suite", "sweep"])
def test_sigterm_ends_the_workers_and_exits_143(tmp_path: Path, command: str) -> None:
    out = tmp_path / "out"
    if command == "suite":
        for name, duration in (("a_short", 0.5), ("b_long", 600), ("c_long", 600), ("d", 600)):
            (tmp_path / f"{name}.yaml").write_text(SCENARIO.format(duration=duration))
        args = ["suite", *(str(tmp_path / f"{n}.yaml") for n in ("a_short", "b_long", "c_long"))]
        args += [str(tmp_path / "d.yaml"), "--baseline", str(tmp_path / "b.json"), "--update"]
        short = out / "a_short.json"
    else:
        (tmp_path / "s.yaml").write_text(SCENARIO.format(duration=600))
        args = ["sweep", str(tmp_path / "s.yaml"), "--grid", "duration=0.5,600,601,602"]
        short = out / "s__duration=0.5__seed=0.json"
    env = {**os.environ, "CI": "true", "UNIMOTO_COMPILED": "0"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "unimoto", *args, "--jobs", "2", "--out", str(out)],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        started = wait_for(
            lambda: proc.poll() is not None or (short.exists() and len(children(proc.pid)) == 2),
            120,
        )
        assert started and proc.poll() is None, proc.communicate()
        workers = children(proc.pid)
        time.sleep(1.0)  # both workers inside a long run's loop
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, stderr
    assert "interrupted by SIGTERM" in stderr and "Traceback" not in stderr, stderr
    assert wait_for(lambda: not any(alive(p) for p in workers), 5), "a worker outlived it"
    # The finished run is whole; the interrupted ones say so; nothing half-written.
    assert json.loads(short.read_text())["status"] == "ok"
    files = sorted(p.name for p in out.iterdir())
    assert not [f for f in files if f.endswith(".part")], files
    others = [out / f for f in files if f.endswith(".json") and out / f != short]
    assert others and all(json.loads(p.read_text())["status"] == "interrupted" for p in others)
    assert len(others) <= 2  # the queued run never started
    assert not any(f.startswith("sweep_") for f in files)  # no table of an unfinished sweep
    assert not (tmp_path / "b.json").exists()  # nor a baseline from an unfinished suite
