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


# --- misuse names the argument --------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"overrides": 5}, "overrides: expected a list of 'key=value' strings"),
        ({"overrides": None}, "overrides: expected a list of 'key=value' strings"),
        ({"overrides": ["duration=1", 7]}, "overrides[1]: expected a 'key=value' string"),
        ({"overrides": {"duration": 1}}, "overrides: expected a list"),
        ({"out_dir": 5}, "out_dir: expected a folder path"),
        ({"progress": "yes"}, "progress: expected True or False"),
    ],
)
def test_a_wrong_argument_raises_scenario_error_naming_it(
    kwargs: dict[str, object], needle: str
) -> None:
    with pytest.raises(ScenarioError) as err:
        unimoto.run("unicycle_circle", **kwargs)  # type: ignore[arg-type]
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_wrong_scenario_argument_raises_scenario_error() -> None:
    with pytest.raises(ScenarioError, match="^scenario: expected a Scenario, a scenario file"):
        unimoto.run(5)  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="^source: expected a Scenario"):
        unimoto.load_scenario(None)  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="^overrides: expected a list"):
        unimoto.load_scenario("unicycle_circle", None)  # type: ignore[arg-type]


def test_a_scenario_object_is_validated_again() -> None:
    good = unimoto.load_scenario("unicycle_circle", ["duration=1", "plant.kind=model"])
    # One built without validation, holding a value the schema refuses: the field is named.
    bad = good.model_copy(update={"duration": -1.0})
    with pytest.raises(ScenarioError, match=r"^unicycle_circle: duration: Input should be"):
        unimoto.run(bad)
    # One whose section is a dict (model_construct): refused naming the field.
    raw = Scenario.model_construct(**{**dict(good), "controller": {"kind": "hinf", "rho": -1}})
    with pytest.raises(ScenarioError, match=r"controller.rho: Input should be greater"):
        unimoto.run(raw)
    with pytest.raises(ScenarioError, match=r"controller.rhoo: unknown key for controller.kind"):
        unimoto.run(Scenario.model_construct(**{**dict(good), "controller": {"rhoo": 1}}))
    # The same values, properly typed, run as the loaded scenario does.
    fixed = Scenario.model_construct(**{**dict(good), "controller": {"kind": "hinf"}})
    assert unimoto.run(fixed).rmse == unimoto.run(good).rmse


def test_arrays_are_a_read_only_mapping() -> None:
    from collections.abc import Mapping

    out = unimoto.run("unicycle_circle", overrides=["duration=1", "plant.kind=model"])
    a = out.arrays
    assert isinstance(a, Mapping)
    names = list(a)  # iterating works: the names of the arrays this run has
    assert {"t", "x", "x_ref", "u", "u_ref", "vel"} <= set(names) and "x_hat" not in names
    assert len(a) == len(names) and dict(a).keys() == set(names)
    assert a["x"] is not None and a.x.shape == (101, 3) and a.x_hat is None
    assert a.state_names == ("x", "y", "theta")
    with pytest.raises(ValueError, match="read-only"):
        a["x"][0, 0] = 1e6
    with pytest.raises(ValueError, match="read-only"):
        out.t[0] = 5.0
    writable = a.copy()
    writable.x[0, 0] = 1e6
    assert a["x"][0, 0] != 1e6  # the copy is its own


def test_an_object_run_does_not_overwrite_the_scenario_s_own_files(tmp_path: Path) -> None:
    sets = ["duration=2", "plant.kind=model"]
    own = unimoto.run("unicycle_circle", out_dir=tmp_path, overrides=sets)
    before = own.json_path.read_bytes()  # type: ignore[union-attr]
    obj = unimoto.run("unicycle_circle", out_dir=tmp_path, overrides=sets, controller=Feedforward())
    assert obj.json_path == tmp_path / "unicycle_circle+Feedforward.json"
    assert obj.metrics["scenario"] == "unicycle_circle+Feedforward"
    assert own.json_path.read_bytes() == before  # type: ignore[union-attr]
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(
        f"unicycle_circle{tag}.{ext}"
        for tag in ("", "+Feedforward")
        for ext in ("json", "npz", "rrd")
    )
