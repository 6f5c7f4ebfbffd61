"""The example trackers in examples/, run as a user runs them: the CLI, examples/ on PYTHONPATH.

Each runs 40 s on the MuJoCo robot from the examples' scenario (started 0.3 m, -0.3 m,
0.2 rad off the reference), on its circle and on the eight. The figures are
deterministic (seeded, no noise): the RMSE of every state is held within RTOL of the
value measured when the examples were written. A 10 % change of any one gain moves at
least one state's RMSE by 1.3 % or more (measured: Kanayama k_x on the circle -1.3 % in
x, k_y +5.1 % in theta, k_theta -5.0 % in theta; pure pursuit's look-ahead -5.1 % in
theta on the circle), so a 1 % band notices a changed law, while the rounding that
differs between machines is many orders of magnitude below it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.helpers import ROOT, cli

RTOL = 0.01
# Measured RMSE [m, m, rad] over the 40 s.
MEASURED = {
    ("kanayama", "circle"): {"x": 0.0343361, "y": 0.0350748, "theta": 0.0462740},
    ("kanayama", "eight"): {"x": 0.0398584, "y": 0.0313022, "theta": 0.0316251},
    ("pure_pursuit", "circle"): {"x": 0.0310755, "y": 0.0272340, "theta": 0.0701171},
    ("pure_pursuit", "eight"): {"x": 0.0326199, "y": 0.0347761, "theta": 0.0729297},
}


@pytest.mark.parametrize(("law", "path"), list(MEASURED))
def test_example_tracker_rmse(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, law: str, path: str
) -> None:
    rest = os.environ.get("PYTHONPATH")
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(ROOT / "examples"), *([rest] if rest else [])])
    )
    scn = ROOT / "examples" / f"unicycle_circle_{law}.yaml"
    res = cli(
        "run", str(scn), "--set", f"reference.path={path}", "--out", str(tmp_path), cwd=tmp_path
    )
    assert res.returncode == 0, res.stderr
    m = json.loads((tmp_path / f"unicycle_circle_{law}.json").read_text())
    assert m["plugins"]["controller"]["factory"] == f"{law}:make_controller"
    for state, value in MEASURED[(law, path)].items():
        assert m["rmse"][state] == pytest.approx(value, rel=RTOL), state
    if path == "circle":
        # Both settle on the circle: the late position error is a millimetre or less
        # (pure pursuit keeps its chord lag, 1.3 mm by the geometry of examples/pure_pursuit.py).
        late = (m["late_rmse"]["x"] ** 2 + m["late_rmse"]["y"] ** 2) ** 0.5
        assert late < 1.5e-3


def test_example_estimator_runs_and_matches_the_built_in_ekf(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """examples/gps_ekf.py, the worked estimator of docs/plugins.md, written from the
    contract alone, in place of the shipped unicycle_flat_circle_ekf's built-in EKF (same
    robot, noise, seed; 10 s on the model plant). Its Euler prediction differs from the
    built-in's RK4 by far less than the noise: measured, the estimation RMSE of x and y
    agree to 0.2 %, theta to 2.4 %."""
    import unimoto

    rest = os.environ.get("PYTHONPATH")
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(ROOT / "examples"), *([rest] if rest else [])])
    )
    scn = ROOT / "examples" / "unicycle_circle_gps_ekf.yaml"
    sets = ["--set", "plant.kind=model", "--set", "duration=10"]
    res = cli("run", str(scn), *sets, "--out", str(tmp_path), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    m = json.loads((tmp_path / "unicycle_circle_gps_ekf.json").read_text())
    assert m["estimator"] == "plugin"
    assert m["plugins"]["estimator"]["factory"] == "gps_ekf:make_estimator"
    own = unimoto.run("unicycle_flat_circle_ekf", overrides=["plant.kind=model", "duration=10"])
    for state in ("x", "y"):
        ours, theirs = m["estimation_rmse"][state], own.metrics["estimation_rmse"][state]
        assert ours == pytest.approx(theirs, rel=0.01), state
        assert ours < 0.5 * 0.05  # well inside the GPS noise of 0.05 m
    assert m["estimation_rmse"]["theta"] == pytest.approx(
        own.metrics["estimation_rmse"]["theta"], rel=0.05
    )
    # Its covariance is consistent enough for the figures to exist (not null).
    assert 0.1 < m["consistency"]["nees"] < 3.0 and 0.5 < m["consistency"]["nis"] < 2.0
