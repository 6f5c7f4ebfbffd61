"""The command line contract: exit codes, one-line errors, outputs, determinism, signals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers import cli, rrd_verify

SHORT = """\
name: short
vehicle: unicycle
duration: 4.0
seed: 3
plant: {kind: model, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
"""
VOLATILE = ("wall_time_s", "timing")


@pytest.mark.parametrize(
    ("text", "override", "needle"),
    [
        (SHORT + "colour: red\n", None, "colour: unknown key"),
        (SHORT.replace("duration: 4.0", "duration: yes"), None, "duration: Input should be"),
        (SHORT.replace("duration: 4.0", "duration: -4"), None, "duration: Input should be greater"),
        (SHORT.replace("kind: hinf", "kind: mpc"), None, "controller.kind: Input should be"),
        (SHORT, "controller.rho=-1", "controller.rho: Input should be greater than or equal"),
        (SHORT, "reference.path=waypoints", "needs reference.waypoints"),
        (SHORT, "controller.rho", "expected KEY=VALUE"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_outputs(
    tmp_path: Path, text: str, override: str | None, needle: str
) -> None:
    scn = tmp_path / "bad.yaml"
    scn.write_text(text)
    out = tmp_path / "out"
    args = ["run", str(scn), "--out", str(out)] + (["--set", override] if override else [])
    res = cli(*args, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert str(scn) in lines[0] or "--set" in lines[0]
    assert needle in lines[0]
    assert "Traceback" not in res.stderr
    assert not out.exists() or not any(out.iterdir())


def test_missing_file_exits_2(tmp_path: Path) -> None:
    res = cli("run", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.strip().endswith("none.yaml: file not found")
    assert not (tmp_path / "o").exists()


def test_run_writes_outputs_and_is_deterministic(tmp_path: Path) -> None:
    scn = tmp_path / "short.yaml"
    scn.write_text(SHORT)
    metrics = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        res = cli("run", str(scn), "--out", str(out), cwd=tmp_path)
        assert res.returncode == 0, res.stderr
        assert "short: status ok" in res.stdout
        assert sorted(p.name for p in out.iterdir()) == ["short.json", "short.npz", "short.rrd"]
        m = json.loads((out / "short.json").read_text())
        for key in VOLATILE:
            m.pop(key)
        m.pop("recording")
        m.pop("arrays")
        m["riccati"].pop("median_us")  # a wall-clock figure
        metrics.append(m)
    assert metrics[0] == metrics[1]  # bit-identical figures (JSON floats are exact reprs)
    m = metrics[0]
    assert m["status"] == "ok" and m["sim_time_s"] == pytest.approx(4.0)
    assert set(m["rmse"]) == {"x", "y", "theta"}
    assert m["riccati"]["solves"] == 400
    assert m["max_abs_error"]["x"] == pytest.approx(0.1, rel=1e-6)
    assert rrd_verify(tmp_path / "out0" / "short.rrd").returncode == 0


def test_infeasible_riccati_still_writes_valid_outputs(tmp_path: Path) -> None:
    scn = tmp_path / "short.yaml"
    scn.write_text(SHORT)
    res = cli(
        "run",
        str(scn),
        "--out",
        str(tmp_path / "o"),
        "--set",
        "controller.rho=0.01",
        "--set",
        "controller.on_infeasible=error",
        cwd=tmp_path,
    )
    assert res.returncode == 1, res.stderr
    m = json.loads((tmp_path / "o" / "short.json").read_text())
    assert m["status"] == "infeasible"
    assert "rho=0.01" in m["message"]
    assert rrd_verify(tmp_path / "o" / "short.rrd").returncode == 0


def test_sigint_midway_writes_interrupted_outputs(tmp_path: Path) -> None:
    scn = tmp_path / "long.yaml"
    scn.write_text(SHORT.replace("duration: 4.0", "duration: 600.0").replace("short", "long"))
    env = {**os.environ, "CI": "true"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "unimoto", "run", str(scn), "--out", str(tmp_path / "o")],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(6.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    m = json.loads((tmp_path / "o" / "long.json").read_text())
    assert m["status"] == "interrupted"
    assert 0.0 < m["sim_time_s"] < 600.0
    assert rrd_verify(tmp_path / "o" / "long.rrd").returncode == 0
    assert not list((tmp_path / "o").glob(".*.part"))


LEAVE = """\
import atexit, sys, threading, time
from pathlib import Path
from unimoto.harness.cli import leave
mark = Path(sys.argv[1])
atexit.register(lambda: mark.write_text("exit handler ran"))
sys.stdout.write("buffered, no newline")  # still in the buffer when leave is called
if sys.argv[2] == "thread":
    def late() -> None:
        time.sleep(0.5)
        print(" / thread done", flush=True)
    threading.Thread(target=late).start()
leave(int(sys.argv[3]))
"""


@pytest.mark.parametrize("mode", ["alone", "thread"])
def test_leave_runs_exit_handlers_flushes_and_keeps_the_code(tmp_path: Path, mode: str) -> None:
    """The command's quick exit (no interpreter teardown) loses nothing a normal exit keeps:
    exit handlers run, buffered output comes out, the code is the one given; with another
    thread running it waits for it, as the normal exit does."""
    mark = tmp_path / "mark.txt"
    res = subprocess.run(
        [sys.executable, "-c", LEAVE, str(mark), mode, "3"], capture_output=True, text=True
    )
    assert res.returncode == 3, res.stderr
    assert mark.read_text() == "exit handler ran"
    want = "buffered, no newline" + (" / thread done\n" if mode == "thread" else "")
    assert res.stdout == want
    assert res.stderr == ""
