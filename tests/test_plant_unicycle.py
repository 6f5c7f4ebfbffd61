"""The MuJoCo unicycle plant: fidelity to eq. 7.1, determinism, reset, mass scaling, scene."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from unimoto.harness.plants.base import PlantFailure
from unimoto.harness.plants.geometry import body_names, visual_geoms
from unimoto.harness.plants.unicycle import (
    MujocoUnicyclePlant,
    quat_mul,
    rate_limit,
    wheel_speeds,
    yaw_of_quat,
    yaw_quat,
)

V, OMEGA = 1.0, 0.5  # [m/s], [rad/s]: a circle of radius V / OMEGA = 2 m
CONTROL_DT = 0.01  # [s]


def fit_circle(p: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares (Kasa) circle through points p (N x 2): centre (2,), radius."""
    x, y = p[:, 0], p[:, 1]
    A = np.column_stack([x, y, np.ones_like(x)])
    c, *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    centre = 0.5 * c[:2]
    return centre, float(np.sqrt(c[2] + centre @ centre))


def run(plant: MujocoUnicyclePlant, inputs: np.ndarray) -> np.ndarray:
    """States (K+1 x 3) of `plant` driven by inputs (K x 2), each held CONTROL_DT."""
    out = [plant.state()]
    for u in inputs:
        plant.advance(u, CONTROL_DT)
        out.append(plant.state())
    return np.array(out)


@pytest.fixture(scope="module")
def circle() -> np.ndarray:
    """30 s of (V, OMEGA) from rest at the origin: states (3001 x 3)."""
    plant = MujocoUnicyclePlant()
    plant.reset(np.zeros(3), np.zeros(2))
    states = run(plant, np.tile([V, OMEGA], (3000, 1)))
    assert plant.failure() is None
    return states


def random_inputs(seed: int, k: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.5, 1.5, k), rng.uniform(-1.0, 1.0, k)])


# --- fidelity ---------------------------------------------------------------------------


def test_circle_radius_within_2_percent(circle: np.ndarray) -> None:
    _, radius = fit_circle(circle[1500:, :2])
    assert abs(radius - V / OMEGA) < 0.02 * V / OMEGA, f"radius {radius:.4f} m (want 2.00)"


def test_circle_centre_drift_below_5_cm(circle: np.ndarray) -> None:
    c_first, _ = fit_circle(circle[:1001, :2])
    c_last, _ = fit_circle(circle[2000:, :2])
    drift = float(np.linalg.norm(c_last - c_first))
    assert drift < 0.05, f"centre drift {drift:.2e} m between first and last 10 s"
    # Turning left (omega > 0) from heading 0 at the origin: the centre is near (0, R), moved
    # ahead by the distance rolled while the wheel commands ramp up (about 0.13 m).
    assert abs(c_last[1] - V / OMEGA) < 0.05 and 0.0 < c_last[0] < 0.2, f"centre {c_last}"


def test_yaw_rate_and_speed_match_command(circle: np.ndarray) -> None:
    late = circle[1500:]
    yaw_rate = (late[-1, 2] - late[0, 2]) / (CONTROL_DT * (len(late) - 1))
    speed = np.linalg.norm(np.diff(late[:, :2], axis=0), axis=1).sum() / (
        CONTROL_DT * (len(late) - 1)
    )
    assert abs(yaw_rate / OMEGA - 1.0) < 0.01, f"yaw rate {yaw_rate:.5f} rad/s (want 0.5)"
    assert abs(speed / V - 1.0) < 0.005, f"speed {speed:.5f} m/s (want 1.0)"


def test_consistent_start_has_no_transient() -> None:
    """Started on the circle with its velocities: no bounce, speed and yaw rate at once."""
    plant = MujocoUnicyclePlant()
    x0 = np.array([1.0, -2.0, 0.7])
    plant.reset(x0, np.array([V, OMEGA]))
    h0 = plant.mj_data.qpos[2]
    dz, speed_err = 0.0, 0.0
    for _ in range(50):
        plant.advance(np.array([V, OMEGA]), 0.001)
        dz = max(dz, abs(plant.mj_data.qpos[2] - h0))
        speed_err = max(speed_err, abs(np.linalg.norm(plant.planar_velocity()) - V))
    assert dz < 1e-5, f"axle height moved {dz:.2e} m in 50 ms"
    assert speed_err < 0.01 * V, f"speed error {speed_err:.2e} m/s in 50 ms"
    theta = plant.state()[2]
    assert abs(theta - (x0[2] + OMEGA * plant.time)) < 1e-2 * OMEGA * plant.time


def test_start_from_rest_stays_put() -> None:
    plant = MujocoUnicyclePlant()
    x0 = np.array([-3.0, 4.0, -2.5])
    plant.reset(x0, np.zeros(2))
    run(plant, np.zeros((100, 2)))
    assert np.max(np.abs(plant.state() - x0)) < 1e-9


# --- determinism and reset ----------------------------------------------------------------


def test_same_inputs_give_bit_identical_states() -> None:
    inputs = random_inputs(0, 200)
    x0, u0 = np.array([0.5, -0.2, 1.0]), np.array([0.8, 0.1])
    a, b = MujocoUnicyclePlant(), MujocoUnicyclePlant()
    a.reset(x0, u0)
    b.reset(x0, u0)
    xa = run(a, inputs)
    pa = a.body_poses()  # refreshes kinematics on `a` only: must not change the physics
    xb = run(b, inputs)
    assert np.array_equal(xa, xb)
    assert pa is not None
    assert np.array_equal(np.array(a.mj_data.qpos), np.array(b.mj_data.qpos))


def test_reset_of_used_plant_reproduces_fresh_plant() -> None:
    inputs = random_inputs(1, 200)
    x0, u0 = np.array([2.0, 1.0, -0.4]), np.array([1.0, -0.3])
    used = MujocoUnicyclePlant()
    used.reset(np.zeros(3), np.zeros(2))
    run(used, random_inputs(2, 150))
    used.reset(x0, u0)
    fresh = MujocoUnicyclePlant()
    fresh.reset(x0, u0)
    assert used.time == fresh.time == 0.0
    assert np.array_equal(run(used, inputs), run(fresh, inputs))


def test_state_after_reset_equals_x0() -> None:
    rng = np.random.default_rng(3)
    plant = MujocoUnicyclePlant()
    for _ in range(5):
        x0 = np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-6, 6)])
        u0 = np.array([rng.uniform(-1, 2), rng.uniform(-1, 1)])
        plant.reset(x0, u0)
        assert np.max(np.abs(plant.state() - x0)) < 1e-6
        vel = u0[0] * np.array([np.cos(x0[2]), np.sin(x0[2])])
        assert np.max(np.abs(plant.planar_velocity() - vel)) < 1e-12
        assert plant.failure() is None


def test_heading_is_unwrapped_past_pi(circle: np.ndarray) -> None:
    # 30 s at 0.5 rad/s turns 15 rad: theta must keep counting, not jump by 2 pi.
    assert circle[-1, 2] > 14.5
    assert np.max(np.abs(np.diff(circle[:, 2]))) < 2 * OMEGA * CONTROL_DT


# --- parameters, failures, poses ------------------------------------------------------------


def test_mass_scale_scales_mass_and_inertia() -> None:
    nominal, heavy = MujocoUnicyclePlant(), MujocoUnicyclePlant(mass_scale=1.3)
    ratio = heavy.mj_model.body_mass.sum() / nominal.mj_model.body_mass.sum()
    assert abs(ratio - 1.3) < 1e-12, f"mass ratio {ratio}"
    assert abs(nominal.total_mass - 14.0) < 1e-12
    np.testing.assert_allclose(
        heavy.mj_model.body_inertia, 1.3 * nominal.mj_model.body_inertia, rtol=1e-12
    )


def test_failure_reports_nan_tip_over_and_bad_input() -> None:
    plant = MujocoUnicyclePlant()
    assert plant.failure() is None
    plant.mj_data.qpos[0] = np.nan
    assert plant.failure() == PlantFailure("diverged", "state is not finite")

    plant.reset(np.zeros(3), np.zeros(2))
    roll = np.array([np.cos(0.4), np.sin(0.4), 0.0, 0.0])  # 0.8 rad about x
    plant.mj_data.qpos[3:7] = roll
    why = plant.failure()
    assert why is not None and why.status == "fell" and "0.80 rad" in why.reason

    plant.reset(np.zeros(3), np.zeros(2))
    plant.advance(np.array([np.nan, 0.0]), CONTROL_DT)
    why = plant.failure()
    assert why is not None and why.status == "diverged" and "not finite" in why.reason
    plant.reset(np.zeros(3), np.zeros(2))
    assert plant.failure() is None


def test_body_poses_follow_the_axle_centre() -> None:
    plant = MujocoUnicyclePlant()
    plant.reset(np.array([1.0, 2.0, 0.3]), np.array([V, OMEGA]))
    plant.advance(np.array([V, OMEGA]), 0.5)
    poses = plant.body_poses()
    assert poses is not None
    pos, quat = poses
    assert plant.body_names == ("chassis", "wheel_left", "wheel_right")
    assert pos.shape == (3, 3) and quat.shape == (3, 4)
    x = plant.state()
    assert np.max(np.abs(pos[0, :2] - x[:2])) < 1e-12
    assert abs(yaw_of_quat(quat[0]) - float(np.angle(np.exp(1j * x[2])))) < 1e-12
    # The wheels sit at +-track/2 along the chassis y axis.
    lateral = np.array([-np.sin(x[2]), np.cos(x[2])])
    assert abs((pos[1, :2] - pos[0, :2]) @ lateral - 0.2) < 1e-3
    assert abs((pos[2, :2] - pos[0, :2]) @ lateral + 0.2) < 1e-3


# --- pure helpers -------------------------------------------------------------------------


def test_wheel_speeds_invert_the_unicycle_kinematics() -> None:
    r, b = 0.1, 0.4
    wl, wr = wheel_speeds(np.array([V, OMEGA]), radius=r, track=b)
    assert (wl, wr) == pytest.approx((9.0, 11.0), abs=1e-12)
    assert 0.5 * r * (wl + wr) == pytest.approx(V, abs=1e-12)
    assert r * (wr - wl) / b == pytest.approx(OMEGA, abs=1e-12)


def test_rate_limit_lands_exactly() -> None:
    cur = np.array([0.0, 1.0])
    tgt = np.array([0.25, 1.0 - 1e-9])
    steps = 0
    while not np.array_equal(cur, tgt):
        new = rate_limit(cur, tgt, 0.1)
        assert np.all(np.abs(new - cur) <= 0.1 + 1e-15)
        cur, steps = new, steps + 1
    assert steps == 3


def test_yaw_of_composed_quaternion_is_exact() -> None:
    tilt = np.array([np.cos(0.01), 0.003, np.sin(0.01), 0.0])
    tilt /= np.linalg.norm(tilt)
    tilt = quat_mul(yaw_quat(-yaw_of_quat(tilt)), tilt)
    for theta in np.linspace(-3.1, 3.1, 7):
        assert abs(yaw_of_quat(quat_mul(yaw_quat(theta), tilt)) - theta) < 1e-12


# --- scene export -------------------------------------------------------------------------


def test_visual_geoms_export_the_wheel_ellipsoids() -> None:
    plant = MujocoUnicyclePlant()
    geoms = {g.name: g for g in plant.geoms}
    assert len(plant.geoms) == plant.mj_model.ngeom
    for side in ("left", "right"):
        tyre = geoms[f"tyre_{side}"]
        assert tyre.kind == "ellipsoid"
        np.testing.assert_array_equal(tyre.size, [0.1, 0.02, 0.1])
        assert plant.body_names[tyre.body] == f"wheel_{side}"
        np.testing.assert_array_equal(tyre.quat, [1.0, 0.0, 0.0, 0.0])
    ground = geoms["ground"]
    assert ground.kind == "plane" and ground.body == -1
    box = geoms["chassis_box"]
    assert box.kind == "box" and plant.body_names[box.body] == "chassis"
    np.testing.assert_allclose(box.size, [0.25, 0.15, 0.05])
    np.testing.assert_allclose(box.pos, [0.1, 0.0, 0.05])


MESH_XML = """
<mujoco>
  <asset>
    <mesh name="tet" vertex="0 0 0  1 0 0  0 2 0  0 0 3"/>
    <material name="red" rgba="1 0 0 1"/>
  </asset>
  <worldbody>
    <body name="b" pos="1 2 3">
      <freejoint/>
      <geom name="m" type="mesh" mesh="tet" pos="0.5 0 0" material="red"/>
      <geom type="sphere" size="0.1" rgba="0 1 0 0.5"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_visual_geoms_export_meshes_in_the_geom_frame() -> None:
    model = mujoco.MjModel.from_xml_string(MESH_XML)
    assert body_names(model) == ("b",)
    mesh, sphere = visual_geoms(model)
    assert mesh.kind == "mesh" and mesh.name == "m" and mesh.body == 0
    assert mesh.vertices is not None and mesh.faces is not None
    assert mesh.vertices.shape == (4, 3) and mesh.faces.shape == (4, 3)
    assert mesh.faces.min() == 0 and mesh.faces.max() == 3
    # MuJoCo recentres the mesh; geom pos / quat put the vertices back where the file had them.
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, mesh.quat)
    body_frame = mesh.pos + mesh.vertices @ rot.reshape(3, 3).T
    want = np.array([[0, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]], dtype=float) + [0.5, 0, 0]
    gap = np.linalg.norm(body_frame[:, None, :] - want[None, :, :], axis=2)  # (4 x 4)
    assert np.max(gap.min(axis=0)) < 1e-6 and np.max(gap.min(axis=1)) < 1e-6  # float32 mesh
    np.testing.assert_allclose(mesh.rgba, [1, 0, 0, 1])  # the material's colour
    assert sphere.name == "geom1" and sphere.kind == "sphere"
    np.testing.assert_allclose(sphere.rgba, [0, 1, 0, 0.5])
