"""The Python API: unimoto.run and unimoto.load_scenario, in memory and with files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import unimoto
from tests.helpers import cli
from unimoto.harness.scenario import Scenario
from unimoto.models.errors import ScenarioError

FRESH = """\
import json, unimoto
out = unimoto.run("unicycle_circle", out_dir=None)
print(json.dumps({"rmse": out.rmse, "status": out.status, "n": len(out.t),
                  "paths": [out.json_path, out.rrd_path, out.npz_path],
                  "files": [k for k in ("recording", "arrays") if k in out.metrics]}))
"""


def test_fresh_interpreter_in_memory_equals_the_cli(tmp_path: Path) -> None:
    res = subprocess.run(
        [sys.executable, "-c", FRESH], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr
    mem = json.loads(res.stdout)
    assert mem["status"] == "ok" and mem["paths"] == [None, None, None]
    assert mem["files"] == []  # the metrics name no recording or arrays file
    assert list(tmp_path.iterdir()) == []  # nothing written
    run = cli("run", "unicycle_circle", "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    m = json.loads((tmp_path / "out" / "unicycle_circle.json").read_text())
    assert mem["rmse"] == m["rmse"]  # the same float64 figures, bit for bit
    assert mem["n"] == 4001


def test_out_dir_as_str_and_overrides_on_a_scenario_object(tmp_path: Path) -> None:
    scn = unimoto.load_scenario("unicycle_circle", ["duration=2", "plant.kind=model"])
    out = unimoto.run(scn, out_dir=str(tmp_path), overrides=["controller.rho=20"])
    assert out.json_path == tmp_path / "unicycle_circle.json"
    assert all(p is not None and p.exists() for p in (out.json_path, out.rrd_path, out.npz_path))
    saved = json.loads(out.json_path.read_text())  # type: ignore[union-attr]
    assert saved["rmse"] == out.rmse and out.t[-1] == pytest.approx(2.0)
    assert unimoto.run(scn).rmse != out.rmse  # the override on the object took effect
    # The arrays are the run's: x, x_ref (N x 3), u (N x 2); no estimator, no estimate.
    assert out.x.shape == out.x_ref.shape == (len(out.t), 3) and out.u.shape == (len(out.t), 2)
    assert out.x_hat is None and out.state_names == ("x", "y", "theta")


class Feedforward:
    """A controller object from Python: the reference's feedforward, no feedback."""

    def reset(self, u0: np.ndarray) -> None:
        self.calls = 0

    def __call__(self, t: float, belief: object, ref: object) -> np.ndarray:
        self.calls += 1
        return np.asarray(ref.input(t))  # type: ignore[attr-defined]


def test_controller_object_equals_the_built_in_it_copies() -> None:
    ff = Feedforward()
    sets = ["duration=4", "plant.kind=model"]
    obj = unimoto.run("unicycle_circle", overrides=sets, controller=ff)
    none = unimoto.run("unicycle_circle", overrides=[*sets, "controller.kind=none"])
    assert ff.calls == 400
    assert obj.rmse == none.rmse  # kind none holds the same feedforward
    assert obj.metrics["controller"] == "plugin"
    assert obj.metrics["plugins"]["controller"] == {
        "object": f"{__name__}.Feedforward",
        "diagnostics": [],
    }


def test_bad_input_raises_scenario_error() -> None:
    with pytest.raises(ScenarioError, match="no shipped scenario has that name"):
        unimoto.run("no_such_scenario")
    with pytest.raises(ScenarioError, match="controller.rho"):
        unimoto.run("unicycle_circle", overrides="controller.rho=-1")
    with pytest.raises(ScenarioError, match="without __call__"):
        unimoto.run("unicycle_circle", controller=object())
    assert unimoto.Scenario is Scenario and unimoto.ScenarioError is ScenarioError
