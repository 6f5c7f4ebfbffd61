"""Whole runs through the harness: the recording holds the run, the warnings and counters
land in the metrics, the suite catches regressions, runs are deterministic."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import cli, rrd_verify
from unimoto.harness.output.recording_read import read_column, read_text, summarize
from unimoto.harness.run import run
from unimoto.harness.scenario import load
from unimoto.models.base import wrap_angle

BASE = """\
vehicle: unicycle
duration: 3.0
seed: 5
plant: {kind: PLANT, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
"""


def scenario_file(tmp_path: Path, name: str, text: str = BASE, plant: str = "model") -> Path:
    p = tmp_path / f"{name}.yaml"
    p.write_text(text.replace("PLANT", plant))
    return p


def test_recording_of_a_mujoco_run_holds_the_run(tmp_path: Path) -> None:
    text = BASE + "estimator: {kind: ekf, measure: [x, y], noise_std: [0.02, 0.02]}\n"
    out = run(scenario=load(scenario_file(tmp_path, "rec", text, "mujoco")), out_dir=tmp_path)
    a = out.arrays
    t, xy = read_column(out.rrd_path, "/top/xy/true", "Points2D:positions")
    assert np.allclose(t, a.t, rtol=0, atol=1e-9)  # sim_time is stored in ns
    assert np.array_equal(xy.reshape(-1, 2), a.x[:, :2].astype(np.float32))
    _, est = read_column(out.rrd_path, "/states/theta/estimate", "Scalars:scalars")
    # Angles are drawn on the reference's branch (same value to rounding, or 2 pi away).
    assert a.x_hat is not None
    np.testing.assert_allclose(wrap_angle(est.ravel() - a.x_hat[:, 2]), 0.0, atol=1e-12)
    assert np.max(np.abs(est.ravel() - a.x_ref[:, 2])) < 0.5
    s = summarize(out.rrd_path)
    assert s.has_blueprint
    for entity in (
        "/top/xy/reference",
        "/top/xy/estimate",
        "/errors/x",
        "/inputs/v/applied",
        "/velocity/x_dot/estimate",
        "/riccati/rho_used",
        "/world/bodies/chassis",
        "/docs/scenario",
        "/docs/metrics",
    ):
        assert entity in s.rows or entity in s.static, entity
    assert s.rows["/world/bodies/chassis"] == len(a.t)
    assert json.loads(read_text(out.rrd_path, "/docs/metrics"))["status"] == "ok"
    assert "vehicle: unicycle" in read_text(out.rrd_path, "/docs/scenario")


def test_same_scenario_same_numbers_on_a_reused_mujoco_plant(tmp_path: Path) -> None:
    scn = load(scenario_file(tmp_path, "det", plant="mujoco"))
    a = run(scenario=scn, out_dir=tmp_path / "a").arrays
    b = run(scenario=scn, out_dir=tmp_path / "b").arrays  # the cached plant, reset
    assert np.array_equal(a.x, b.x) and np.array_equal(a.u, b.u)
    ma = json.loads((tmp_path / "a" / "det.json").read_text())
    mb = json.loads((tmp_path / "b" / "det.json").read_text())
    assert ma["rmse"] == mb["rmse"] and ma["late_rmse"] == mb["late_rmse"]


def test_heading_only_is_flagged_unobservable(tmp_path: Path) -> None:
    text = BASE + "estimator: {kind: ekf, measure: [theta], noise_std: [0.01]}\n"
    m = run(scenario=load(scenario_file(tmp_path, "hdg", text)), out_dir=tmp_path).metrics
    assert m["observability"]["rank_min"] == 1
    assert m["observability"]["unobservable"] == ["x", "y"]
    assert m["observability"]["unobservable_fraction"] == {"x": 1.0, "y": 1.0}
    assert any("x, y" in w and "[theta]" in w for w in m["warnings"])
    m = run(
        scenario=load(scenario_file(tmp_path, "gps", BASE + "estimator: {kind: ekf}\n")),
        out_dir=tmp_path,
    ).metrics
    assert m["observability"]["unobservable"] == [] and m["warnings"] == []


def test_flatness_singularity_events_are_counted(tmp_path: Path) -> None:
    slow = BASE.replace("speed: 1.0", "speed: 0.05").replace(
        "controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}",
        "controller: {kind: flatness, xi_min: 0.1}",
    )
    m = run(scenario=load(scenario_file(tmp_path, "slow", slow)), out_dir=tmp_path).metrics
    assert m["singular_events"] > 100  # the reference speed (0.05) is below xi_min (0.1)
    fast = slow.replace("speed: 0.05", "speed: 1.0")
    m = run(scenario=load(scenario_file(tmp_path, "fast", fast)), out_dir=tmp_path).metrics
    assert m["singular_events"] == 0


def test_literal_law_leaves_a_steady_error(tmp_path: Path) -> None:
    text = BASE.replace("duration: 3.0", "duration: 30.0")
    path = scenario_file(tmp_path, "ff", text)
    with_ff = run(scenario=load(path), out_dir=tmp_path).metrics["late_rmse"]
    without = run(
        scenario=load(path, ["controller.feedforward=false", "name=noff"]), out_dir=tmp_path
    ).metrics["late_rmse"]
    assert with_ff["x"] < 1e-6 and with_ff["y"] < 1e-6
    assert np.hypot(without["x"], without["y"]) > 0.05  # docs/mathematics.md: about 0.14 m


def test_suite_passes_then_catches_a_20_percent_regression(tmp_path: Path) -> None:
    scen = tmp_path / "scen"
    scen.mkdir()
    scenario_file(scen, "case")
    baseline = tmp_path / "baseline.json"
    res = cli(
        "suite",
        str(scen),
        "--baseline",
        str(baseline),
        "--update",
        "--out",
        str(tmp_path / "o"),
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    res = cli(
        "suite", str(scen), "--baseline", str(baseline), "--out", str(tmp_path / "o"), cwd=tmp_path
    )
    assert res.returncode == 0, res.stdout
    assert "0 regressions" in res.stdout
    # The same scenario made 20 % worse: a larger initial error scales the RMSE.
    scenario_file(
        scen, "case", BASE.replace("x: 0.1, y: -0.1, theta: 0.05", "x: 0.12, y: -0.12, theta: 0.06")
    )
    res = cli(
        "suite", str(scen), "--baseline", str(baseline), "--out", str(tmp_path / "o"), cwd=tmp_path
    )
    assert res.returncode == 1
    assert "REGRESSION case: rmse.x" in res.stdout
    # A baseline figure tightened by hand, on the original scenario.
    scenario_file(scen, "case")
    tree = json.loads(baseline.read_text())
    tree["scenarios"]["case"]["rmse"]["theta"] *= 0.5
    baseline.write_text(json.dumps(tree))
    res = cli(
        "suite", str(scen), "--baseline", str(baseline), "--out", str(tmp_path / "o"), cwd=tmp_path
    )
    assert res.returncode == 1
    assert "REGRESSION case: rmse.theta" in res.stdout


def test_inspect_and_plot_commands(tmp_path: Path) -> None:
    path = scenario_file(tmp_path, "look")
    assert cli("run", str(path), "--out", str(tmp_path / "o"), cwd=tmp_path).returncode == 0
    res = cli("inspect", str(tmp_path / "o" / "look.json"), cwd=tmp_path)
    assert res.returncode == 0 and "ok" in res.stdout and "theta" in res.stdout
    res = cli("inspect", str(tmp_path / "o" / "look.rrd"), cwd=tmp_path)
    assert res.returncode == 0 and "/top/xy/true" in res.stdout
    res = cli("plot", str(tmp_path / "o" / "look.json"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    pngs = sorted(p.name for p in (tmp_path / "o").glob("*.png"))
    assert pngs == [
        "look_attenuation.png",  # an H-infinity run: the check of eq. 7.112
        "look_errors.png",
        "look_inputs.png",
        "look_path.png",
        "look_path_frame.png",
        "look_states.png",
    ]
    res = cli("inspect", str(tmp_path / "missing.rrd"), cwd=tmp_path)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("path", ["parking", "waypoints"])
def test_other_unicycle_paths_track_on_the_model_plant(tmp_path: Path, path: str) -> None:
    text = BASE.replace("duration: 3.0", "duration: 14.0").replace("path: circle", f"path: {path}")
    if path == "waypoints":
        text = text.replace("speed: 1.0", "speed: 1.0, waypoints: [[0, 0], [3, 1], [5, 4], [4, 7]]")
    text = text.replace("q: [10, 10, 10]", "q: [10, 10, 10], on_infeasible: hold")
    m = run(scenario=load(scenario_file(tmp_path, path, text)), out_dir=tmp_path).metrics
    assert m["status"] == "ok"
    assert m["late_rmse"]["x"] < 1e-2 and m["late_rmse"]["y"] < 1e-2


MOTO_NO_CONTROL = """\
vehicle: motorcycle
duration: 5.0
seed: 0
plant: {kind: mujoco, timestep: 0.001}
reference: {path: lane_change, speed: 5.0}
initial_error: {phi_dot: 0.05}
controller: {kind: none}
"""


def test_a_motorcycle_without_control_falls_and_still_records(tmp_path: Path) -> None:
    path = tmp_path / "nofb.yaml"
    path.write_text(MOTO_NO_CONTROL)
    res = cli("run", str(path), "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert res.returncode == 1, res.stderr
    m = json.loads((tmp_path / "o" / "nofb.json").read_text())
    assert m["status"] == "fell"
    assert "exceeds 1 rad" in m["message"]
    assert 0.5 < m["failed_at_s"] < 3.0
    assert m["sim_time_s"] == pytest.approx(m["failed_at_s"])
    assert rrd_verify(tmp_path / "o" / "nofb.rrd").returncode == 0
    s = summarize(tmp_path / "o" / "nofb.rrd")
    assert s.time_range is not None and s.time_range[1] == pytest.approx(m["failed_at_s"])


def test_odometry_channels_replace_the_command_in_the_prediction(tmp_path: Path) -> None:
    # The plant executes the command plus seeded input noise; wheel odometry and a yaw
    # gyro see what it executed, the command alone does not. GPS only at 1 Hz.
    text = BASE.replace("duration: 3.0", "duration: 20.0") + (
        "disturbance: {input_noise_std: [0.2, 0.2]}\n"
        "estimator: {kind: ekf, measure: [x, y, v, omega], noise_std: [0.05, 0.05, 0.01, 0.005],"
        " rate_hz: [1, 1, 100, 100], process_var: 0.001, initial_std: 0.1}\n"
    )
    path = scenario_file(tmp_path, "odo", text)
    with_odo = run(scenario=load(path), out_dir=tmp_path).metrics["estimation_rmse"]
    without = run(
        scenario=load(
            path,
            [
                "estimator.measure=[x, y]",
                "estimator.noise_std=[0.05, 0.05]",
                "estimator.rate_hz=[1, 1]",
                "name=noodo",
            ],
        ),
        out_dir=tmp_path,
    ).metrics["estimation_rmse"]
    assert with_odo["theta"] < 0.7 * without["theta"], (with_odo, without)  # measured 0.51
    assert with_odo["x"] < without["x"] and with_odo["y"] < without["y"]


def test_sensors_put_due_odometry_in_place_of_the_command() -> None:
    from unimoto.harness.sensors import Sensors
    from unimoto.models.unicycle import unicycle_model

    s = Sensors.build(unicycle_model(), ["x", "omega"], [0.1, 1e-9], [100.0, 50.0], 100.0)
    assert list(s.idx) == [0] and list(s.inputs.idx) == [1]
    rng = np.random.default_rng(0)
    cmd, executed = np.array([1.0, 0.5]), np.array([0.9, 0.3])
    u0 = s.input_for_prediction(cmd, executed, 0, rng)  # step 0: the 50 Hz gyro is due
    u1 = s.input_for_prediction(cmd, executed, 1, rng)  # step 1: it is not
    assert u0[0] == 1.0 and abs(u0[1] - 0.3) < 1e-8
    assert np.array_equal(u1, cmd)
    assert np.isnan(s.noise_std_by_state(3)[1]) and s.noise_std_by_state(3)[0] == 0.1
