"""The Rerun recording: file integrity, exact read-back, layout, atomic writes, inspect."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from unimoto.harness.output.arrays import GeomVisual, RunArrays
from unimoto.harness.output.describe import describe
from unimoto.harness.output.recording import quat_wxyz_to_xyzw, write_recording
from unimoto.harness.output.recording_read import read_column, read_static, read_text, summarize
from unimoto.models.base import wrap_angle
from unimoto.models.errors import ScenarioError

SCENARIO = "name: synthetic_circle\nvehicle: unicycle\nduration: 4.0\n"
METRICS = {
    "scenario": "synthetic_circle",
    "status": "ok",
    "message": "",
    "rmse": {"x": 0.0123, "y": 0.0456, "theta": 0.0078},
}
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def make_arrays(
    n_steps: int = 400, *, seed: int = 0, estimate: bool = True, bodies: bool = True
) -> RunArrays:
    """A seeded noisy run around a circle R = 2 m: 3 states, 2 inputs, two bodies, every geom."""
    rng = np.random.default_rng(seed)
    a = RunArrays.allocate(
        n_steps,
        ("x", "y", "theta"),
        ("v", "omega"),
        with_estimate=estimate,
        angle_states=(2,),
        n_bodies=2 if bodies else 0,
    )
    N = n_steps + 1
    t = np.arange(N) * 0.01
    ang = 0.5 * t
    a.t[:] = t
    a.x_ref[:] = np.column_stack([2 * np.cos(ang), 2 * np.sin(ang), ang + np.pi / 2])
    a.x[:] = a.x_ref + 0.01 * rng.standard_normal((N, 3))
    a.x[:, 2] += 2 * np.pi * (t > 1.0)  # the true heading is unwrapped once: errors must wrap
    a.u[:] = np.array([1.0, 0.5]) + 0.01 * rng.standard_normal((N, 2))
    a.u_ref[:] = [1.0, 0.5]
    a.vel[:] = np.column_stack([-np.sin(ang), np.cos(ang)])
    if estimate:
        assert a.x_hat is not None and a.vel_hat is not None
        a.x_hat[:] = a.x + 0.005 * rng.standard_normal((N, 3))
        a.vel_hat[:] = a.vel + 0.01 * rng.standard_normal((N, 2))
    a.rho_used[:] = 10.0
    a.rho_used[::7] = 12.5
    a.solve_us[1:] = 40.0 + rng.random(N - 1)  # solve_us[0] stays nan: no solve before step 0
    a.feasible[::7] = False
    if bodies:
        assert a.body_pos is not None and a.body_quat is not None
        a.body_pos[:, 0, :2] = a.x[:, :2]
        a.body_pos[:, 0, 2] = 0.1
        a.body_pos[:, 1] = a.body_pos[:, 0] + [0.0, 0.0, 0.3]
        half = a.x[:, 2] / 2
        a.body_quat[:, :, 0] = np.cos(half)[:, None]
        a.body_quat[:, :, 1:3] = 0.0
        a.body_quat[:, :, 3] = np.sin(half)[:, None]
        a.body_names = ("chassis", "wheel 1")
        grey = np.array([0.5, 0.5, 0.5, 1.0])
        z3 = np.zeros(3)
        tetra = 0.1 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
        a.geoms = [
            GeomVisual("floor", -1, "plane", np.array([0.0, 0.0, 0.1]), z3, IDENTITY, grey),
            GeomVisual("frame", 0, "box", np.array([0.2, 0.1, 0.05]), z3, IDENTITY, grey),
            GeomVisual(
                "lamp", 0, "sphere", np.array([0.05, 0, 0]), np.array([0.2, 0, 0]), IDENTITY, grey
            ),
            GeomVisual("tyre", 1, "ellipsoid", np.array([0.1, 0.02, 0.1]), z3, IDENTITY, grey),
            GeomVisual("hub", 1, "cylinder", np.array([0.05, 0.1, 0]), z3, IDENTITY, grey),
            GeomVisual(
                "axle",
                1,
                "capsule",
                np.array([0.02, 0.1, 0]),
                z3,
                np.array([np.sqrt(0.5), np.sqrt(0.5), 0, 0]),
                grey,
            ),
            GeomVisual(
                "",
                0,
                "mesh",
                z3,
                z3,
                IDENTITY,
                grey,
                vertices=tetra,
                faces=np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]),
            ),
        ]
    return a


@pytest.fixture(scope="module")
def arrays() -> RunArrays:
    return make_arrays()


@pytest.fixture(scope="module")
def rrd(tmp_path_factory: pytest.TempPathFactory, arrays: RunArrays) -> Path:
    path = tmp_path_factory.mktemp("rec") / "run.rrd"
    seconds = write_recording(path, arrays, scenario_yaml=SCENARIO, metrics=METRICS)
    assert seconds > 0.0
    return path


def _rerun_cli() -> list[str]:
    exe = shutil.which("rerun")
    return [exe] if exe else [sys.executable, "-m", "rerun"]


def _cli_env(home: Path) -> dict[str, str]:
    # A private config dir: `analytics disable` must not touch the user's settings.
    return {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config")}


def test_rrd_verify_passes(rrd: Path, tmp_path: Path) -> None:
    env = _cli_env(tmp_path)
    subprocess.run(
        [*_rerun_cli(), "analytics", "disable"],
        env=env,
        capture_output=True,
        check=True,
        timeout=60,
    )
    out = subprocess.run(
        [*_rerun_cli(), "rrd", "verify", str(rrd)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    # And the check can fail: the same file without its last 1000 bytes (the footer) does not.
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(rrd.read_bytes()[:-1000])
    bad = subprocess.run(
        [*_rerun_cli(), "rrd", "verify", str(cut)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode != 0


def test_true_path_reads_back_at_float32(rrd: Path, arrays: RunArrays) -> None:
    t, xy = read_column(rrd, "/top/xy/true", "Points2D:positions")
    assert xy.dtype == np.float32 and xy.shape == (len(arrays.t), 2)
    np.testing.assert_array_equal(xy, arrays.x[:, :2].astype(np.float32))
    np.testing.assert_allclose(xy, arrays.x[:, :2], rtol=0, atol=2.5e-7)  # float32 at 2 m
    np.testing.assert_allclose(t, arrays.t, rtol=0, atol=1e-9)  # sim_time is stored in ns
    _, ref = read_column(rrd, "/top/xy/reference", "Points2D:positions")
    np.testing.assert_array_equal(ref, arrays.x_ref[:, :2].astype(np.float32))
    _, est = read_column(rrd, "/top/xy/estimate", "Points2D:positions")
    assert arrays.x_hat is not None
    np.testing.assert_array_equal(est, arrays.x_hat[:, :2].astype(np.float32))


def test_scalars_read_back_at_float64(rrd: Path, arrays: RunArrays) -> None:
    _, th = read_column(rrd, "/states/theta/true", "Scalars:scalars")
    assert th.dtype == np.float64
    # Drawn on the reference's branch: the true heading's 2 pi jump is gone from the plot,
    # and elsewhere the value is the state's own to rounding.
    x, ref = arrays.x[:, 2], arrays.x_ref[:, 2]
    np.testing.assert_array_equal(th, ref + wrap_angle(x - ref))
    turns = (th - x) / (2 * np.pi)
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
    assert np.any(np.round(turns) != 0) and np.max(np.abs(th - ref)) < 0.1
    _, e = read_column(rrd, "/errors/theta", "Scalars:scalars")
    np.testing.assert_array_equal(e, wrap_angle(arrays.x[:, 2] - arrays.x_ref[:, 2]))
    assert np.max(np.abs(e)) < 0.1  # the 2 pi jump of the true heading is wrapped away
    _, u = read_column(rrd, "/inputs/omega/applied", "Scalars:scalars")
    np.testing.assert_array_equal(u, arrays.u[:, 1])
    _, feas = read_column(rrd, "/riccati/feasible", "Scalars:scalars")
    np.testing.assert_array_equal(feas, arrays.feasible.astype(np.float64))
    # The nan before the first solve is left out, not written as a sample.
    t, us = read_column(rrd, "/riccati/solve_us", "Scalars:scalars")
    np.testing.assert_array_equal(us, arrays.solve_us[1:])
    np.testing.assert_allclose(t, arrays.t[1:], atol=1e-9)


def test_body_poses_are_xyzw(rrd: Path, arrays: RunArrays) -> None:
    assert arrays.body_pos is not None and arrays.body_quat is not None
    _, pos = read_column(rrd, "/world/bodies/wheel_1", "Transform3D:translation")
    np.testing.assert_array_equal(pos, arrays.body_pos[:, 1].astype(np.float32))
    _, q = read_column(rrd, "/world/bodies/chassis", "Transform3D:quaternion")
    np.testing.assert_allclose(q, quat_wxyz_to_xyzw(arrays.body_quat[:, 0]), atol=1e-7)
    np.testing.assert_allclose(q[:, :2], 0.0)  # x, y, z, w: a yaw has no x or y part
    np.testing.assert_allclose(q[:, 2], np.sin(arrays.x[:, 2] / 2), atol=1e-7)
    np.testing.assert_allclose(q[:, 3], arrays.body_quat[:, 0, 0], atol=1e-7)


def test_geometry_matches_mujoco_conventions(rrd: Path, arrays: RunArrays) -> None:
    cap = read_static(rrd, "/world/bodies/wheel_1/axle", "Capsules3D:translations")
    np.testing.assert_allclose(cap, [[0.0, 0.0, -0.1]], atol=1e-7)  # centred like MuJoCo's
    lengths = read_static(rrd, "/world/bodies/wheel_1/axle", "Capsules3D:lengths")
    np.testing.assert_allclose(lengths, [0.2], atol=1e-7)
    q = read_static(rrd, "/world/bodies/wheel_1/axle", "Transform3D:quaternion")
    np.testing.assert_allclose(q, [[np.sqrt(0.5), 0, 0, np.sqrt(0.5)]], atol=1e-7)
    cyl = read_static(rrd, "/world/bodies/wheel_1/hub", "Cylinders3D:lengths")
    np.testing.assert_allclose(cyl, [0.2], atol=1e-7)
    sph = read_static(rrd, "/world/bodies/chassis/lamp", "Ellipsoids3D:half_sizes")
    np.testing.assert_allclose(sph, [[0.05, 0.05, 0.05]], atol=1e-7)
    off = read_static(rrd, "/world/bodies/chassis/lamp", "Transform3D:translation")
    np.testing.assert_allclose(off, [[0.2, 0.0, 0.0]], atol=1e-7)
    mesh = arrays.geoms[-1]
    assert mesh.vertices is not None
    v = read_static(rrd, "/world/bodies/chassis/geom6", "Mesh3D:vertex_positions")
    np.testing.assert_allclose(v, mesh.vertices, atol=1e-7)
    box = read_static(rrd, "/world/bodies/chassis/frame", "Boxes3D:half_sizes")
    np.testing.assert_allclose(box, [[0.2, 0.1, 0.05]], atol=1e-7)


def test_layout_docs_and_blueprint(rrd: Path, arrays: RunArrays) -> None:
    s = summarize(rrd)
    N = len(arrays.t)
    expected_rows = {
        "/world/bodies/chassis": N,
        "/world/bodies/wheel_1": N,
        "/top/xy/reference": N,
        "/top/xy/true": N,
        "/top/xy/estimate": N,
        "/top/xy/vehicle": N,
        "/velocity/x_dot/true": N,
        "/velocity/y_dot/estimate": N,
        "/riccati/rho_used": N,
        "/riccati/feasible": N,
        "/riccati/solve_us": N - 1,
    }
    for name in arrays.state_names:
        for leaf in ("true", "reference", "estimate"):
            expected_rows[f"/states/{name}/{leaf}"] = N
        expected_rows[f"/errors/{name}"] = N
    for name in arrays.input_names:
        expected_rows[f"/inputs/{name}/applied"] = N
        expected_rows[f"/inputs/{name}/reference"] = N
    for entity, rows in expected_rows.items():
        assert s.rows.get(entity) == rows, entity
    geoms = {
        "/world/static/floor",
        "/world/bodies/chassis/frame",
        "/world/bodies/chassis/lamp",
        "/world/bodies/wheel_1/tyre",
        "/world/bodies/wheel_1/hub",
        "/world/bodies/wheel_1/axle",
        "/world/bodies/chassis/geom6",
        "/docs/scenario",
        "/docs/metrics",
        "/world/paths/reference",
    }
    assert geoms <= s.static
    assert "/world/ground" not in s.static  # the plant's floor is the ground
    assert s.time_range is not None
    np.testing.assert_allclose(s.time_range, (0.0, arrays.t[-1]), atol=1e-9)
    assert read_text(rrd, "/docs/scenario") == SCENARIO
    assert json.loads(read_text(rrd, "/docs/metrics")) == METRICS
    assert s.has_blueprint
    reader = RrdReader(rrd)
    bp = reader.store(store=reader.blueprints()[0]).summary()
    assert bp.count("ViewBlueprint:class_identifier") >= 2 + 3 + 3 + 2 + 2 + 3  # scene, panels
    assert "VisibleTimeRanges:ranges" in bp  # the full-history path view
    # What the viewer check found missing: a camera on the vehicle, opened at the run's end,
    # legends out of the start-up's way.
    for column in (
        "EyeControls3D:tracking_entity",
        "TimePanelBlueprint:play_state",
        "PlotLegend:corner",
    ):
        assert column in bp, column
    # Only the final file is left in the directory: no temporary file.
    assert sorted(p.name for p in rrd.parent.iterdir()) == ["run.rrd"]


def test_without_estimate_or_bodies(tmp_path: Path) -> None:
    a = make_arrays(100, seed=3, estimate=False, bodies=False)
    path = tmp_path / "model.rrd"
    write_recording(path, a, scenario_yaml=SCENARIO, metrics=METRICS)
    s = summarize(path)
    assert not any(e.endswith("/estimate") for e in s.rows)
    assert not any(e.startswith("/world/bodies") for e in s.rows)
    assert "/world/ground" in s.static  # a plant without a floor gets one
    _, q = read_column(path, "/world/vehicle", "Transform3D:quaternion")
    # The marker turns by the heading: (0, 0, sin(theta/2), cos(theta/2)).
    np.testing.assert_allclose(q[:, 2], np.sin(a.x[:, 2] / 2), atol=1e-7)
    np.testing.assert_allclose(q[:, 3], np.cos(a.x[:, 2] / 2), atol=1e-7)


def test_failed_write_leaves_no_file(tmp_path: Path) -> None:
    a = make_arrays(50, seed=1)
    a.geoms.append(GeomVisual("odd", 0, "hfield", np.ones(3), np.zeros(3), IDENTITY, np.ones(4)))
    path = tmp_path / "run.rrd"
    with pytest.raises(ValueError, match="hfield"):
        write_recording(path, a, scenario_yaml=SCENARIO, metrics=METRICS)
    assert list(tmp_path.iterdir()) == []
    # A recording already under the final name survives a failed rewrite untouched.
    good = make_arrays(50, seed=2)
    write_recording(path, good, scenario_yaml=SCENARIO, metrics=METRICS)
    before = path.read_bytes()
    with pytest.raises(ValueError):
        write_recording(path, a, scenario_yaml=SCENARIO, metrics=METRICS)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]


def test_write_cost(tmp_path: Path) -> None:
    """Prints the write cost per sample (measured, not asserted: machines are noisy)."""
    for n_steps in (400, 4000):
        a = make_arrays(n_steps, seed=4)
        path = tmp_path / f"cost{n_steps}.rrd"
        seconds = write_recording(path, a, scenario_yaml=SCENARIO, metrics=METRICS)
        N = n_steps + 1
        print(f"write_recording N={N}: {seconds * 1e3:.1f} ms, {seconds / N * 1e6:.2f} us/sample")
        assert summarize(path).rows["/states/x/true"] == N


def test_describe_rrd_and_json(rrd: Path, tmp_path: Path) -> None:
    text = describe(rrd)
    assert "status: ok" in text
    assert "x 0.0123" in text and "theta 0.0078" in text
    assert "blueprint stored" in text and "sim_time 0.000 .. 4.000 s" in text
    assert any(line.split() == ["/states/x/true", "401", "+static"] for line in text.splitlines())
    m = {
        **METRICS,
        "sim_time_s": 4.0,
        "wall_time_s": 0.5,
        "late_rmse": {"x": 0.001},
        "estimation_rmse": {"x": 0.002},
        "warnings": ["roll is unobservable"],
        "status": "fell",
        "message": "roll exceeded 1.2 rad",
    }
    js = tmp_path / "run.json"
    js.write_text(json.dumps(m))
    text = describe(js)
    for part in (
        "status: fell  (roll exceeded 1.2 rad)",
        "sim time: 4.000 s",
        "late rmse: x 0.001",
        "estimation rmse: x 0.002",
        "warnings: 1",
        "- roll is unobservable",
    ):
        assert part in text


def test_describe_errors(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="no such file"):
        describe(tmp_path / "missing.rrd")
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording at all" * 10)
    with pytest.raises(ScenarioError, match=str(junk)):
        describe(junk)
    bad = tmp_path / "bad.json"
    bad.write_text("{nope")
    with pytest.raises(ScenarioError, match="bad.json"):
        describe(bad)
    with pytest.raises(ScenarioError, match="expected a .rrd"):
        describe(bad.rename(tmp_path / "bad.txt"))


def test_repeated_geom_names_and_numpy_metrics(tmp_path: Path) -> None:
    a = make_arrays(30, seed=6)
    g = a.geoms[1]
    a.geoms = [g, GeomVisual(g.name, 0, "sphere", np.array([0.3, 0, 0]), g.pos, g.quat, g.rgba)]
    path = tmp_path / "dup.rrd"
    metrics = {"status": "ok", "riccati": {"solves": np.int64(30), "median_us": np.float64(41.5)}}
    write_recording(path, a, scenario_yaml=SCENARIO, metrics=metrics)
    box = read_static(path, "/world/bodies/chassis/frame", "Boxes3D:half_sizes")
    np.testing.assert_allclose(box, [[0.2, 0.1, 0.05]], atol=1e-7)
    ball = read_static(path, "/world/bodies/chassis/frame_2", "Ellipsoids3D:half_sizes")
    np.testing.assert_allclose(ball, [[0.3, 0.3, 0.3]], atol=1e-7)
    back = json.loads(read_text(path, "/docs/metrics"))
    assert back["riccati"] == {"solves": 30, "median_us": 41.5}
