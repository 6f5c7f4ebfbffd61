"""The MuJoCo motorcycle plant: instability, reset, contact point, servos, determinism."""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import pytest

from unimoto.harness.plants.base import PlantFailure
from unimoto.harness.plants.motorcycle import MujocoMotorcyclePlant, ground_contact
from unimoto.models.motorcycle import MotorcycleParams, lean_for_turn

DT = 0.01  # control period [s]


@pytest.fixture(scope="module")
def plant() -> MujocoMotorcyclePlant:
    return MujocoMotorcyclePlant()


def _run(pl: MujocoMotorcyclePlant, x0, u, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """Hold u from x0 until t_end or a failure; returns times (N,) and states (N x 7)."""
    pl.reset(np.asarray(x0, dtype=float), np.zeros(2))
    ts, xs = [pl.time], [pl.state()]
    while pl.time < t_end - 1e-9 and pl.failure() is None:
        pl.advance(np.asarray(u, dtype=float), DT)
        ts.append(pl.time)
        xs.append(pl.state())
    return np.array(ts), np.array(xs)


def test_params_measured_from_the_compiled_model(plant: MujocoMotorcyclePlant) -> None:
    p = plant.params
    assert p.p == pytest.approx(1.4, abs=1e-9)
    assert 0.55 < p.b < 0.65 and 0.5 < p.h < 0.6
    assert p.g == pytest.approx(9.81)
    total = plant.mjmodel.body_subtreemass[1]
    assert 150.0 <= total <= 250.0
    assert plant.model.name == "motorcycle"
    assert len(plant.body_names) == plant.mjmodel.nbody - 1
    pos, quat = plant.body_poses()
    assert pos.shape == (plant.mjmodel.nbody - 1, 3) and quat.shape == (plant.mjmodel.nbody - 1, 4)


def test_open_loop_roll_kick_falls(plant: MujocoMotorcyclePlant) -> None:
    """5 m/s, steering held (u = 0), roll-rate kick 0.05 rad/s: the bike falls over."""
    t, x = _run(plant, [0, 0, 0, 0, 0.05, 5.0, 0], [0, 0], 5.0)
    why = plant.failure()
    assert why is not None and why.status == "fell"
    assert why.reason.startswith("roll +") and why.reason.endswith("rad exceeds 1 rad")
    assert 0.5 < t[-1] < 3.0  # measured: 1.30 s
    assert np.all(np.abs(x[:-1, 3]) <= 1.0)
    # Roll grows at about sqrt(g/h), a little slower (the frame's own roll inertia).
    i, j = np.searchsorted(t, 0.4), np.searchsorted(t, 0.9)
    rate = np.log(x[j, 3] / x[i, 3]) / (t[j] - t[i])
    lam = np.sqrt(plant.params.g / plant.params.h)
    assert 0.85 * lam < rate < 1.0 * lam  # measured 0.94 sqrt(g/h)


def test_upright_without_kick_stays_up(plant: MujocoMotorcyclePlant) -> None:
    t, x = _run(plant, [0, 0, 0.7, 0, 0, 5.0, 0], [0, 0], 0.5)
    assert plant.failure() is None
    assert np.abs(x[:, 3]).max() < 0.05  # measured about 1e-11
    assert np.abs(x[:, 5] - 5.0).max() < 2e-3  # speed held
    assert np.abs(x[:, 2] - 0.7).max() < 1e-6  # heading held


def test_state_after_reset_equals_x0(plant: MujocoMotorcyclePlant) -> None:
    rng = np.random.default_rng(4)
    for _ in range(10):
        x0 = np.array(
            [
                rng.uniform(-20, 20),
                rng.uniform(-20, 20),
                rng.uniform(-3, 3),
                rng.uniform(-0.6, 0.6),
                rng.uniform(-1, 1),
                rng.uniform(0, 12),
                rng.uniform(-0.4, 0.4),
            ]
        )
        plant.reset(x0, np.array([0.0, rng.uniform(-0.5, 0.5)]))
        assert plant.time == 0.0
        np.testing.assert_allclose(plant.state(), x0, atol=1e-9)
        # The rear contact rolls at v along the heading, up to the frame's small pitch (the
        # front tyre resting on the ground) times the lean.
        heading = np.array([np.cos(x0[2]), np.sin(x0[2])])
        vel = plant.planar_velocity()
        assert np.dot(vel, heading) == pytest.approx(x0[5], abs=1e-9)
        assert abs(heading[0] * vel[1] - heading[1] * vel[0]) <= 0.01 * x0[5]


def test_resting_on_the_tyres_without_bounce(plant: MujocoMotorcyclePlant) -> None:
    plant.reset(np.array([0, 0, 0, 0, 0, 5.0, 0]), np.zeros(2))
    d = plant.mjdata
    z0 = d.qpos[2]
    vz = []
    for _ in range(50):
        plant.advance(np.zeros(2), 0.001)
        vz.append(d.qvel[2])
    assert np.abs(vz).max() < 1e-3  # measured 7e-5 m/s
    assert abs(d.qpos[2] - z0) < 1e-5
    assert d.ncon == 2


def test_contact_point_is_off_the_axle_projection_at_a_lean(plant: MujocoMotorcyclePlant) -> None:
    r = float(plant.mjmodel.geom("rear_tyre").size[0])
    for phi in (0.4, -0.25):
        plant.reset(np.array([1.0, 2.0, 0.0, phi, 0, 5.0, 0]), np.zeros(2))
        x = plant.state()
        axle = plant.mjdata.xpos[plant.mjmodel.body("rear_wheel").id]
        # Leaning right (phi > 0) puts the axle to the right (-y) of the contact point.
        assert x[1] - axle[1] == pytest.approx(r * np.sin(phi), rel=2e-3)
        assert x[0] == pytest.approx(axle[0], abs=1e-12)


def test_ground_contact_formula() -> None:
    # A wheel of radius 0.3 leaned by 0.5 rad about x: contact 0.3 sin(0.5) to its side.
    phi = 0.5
    axle = np.array([0.0, np.cos(phi), np.sin(phi)])  # e_y rotated about x by phi
    centre = np.array([2.0, 0.0, 0.3 * np.cos(phi)])
    c = ground_contact(centre, axle)
    np.testing.assert_allclose(c, [2.0, 0.3 * np.sin(phi), 0.0], atol=1e-15)


def test_mass_scale_scales_mass_and_keeps_params(plant: MujocoMotorcyclePlant) -> None:
    heavy = MujocoMotorcyclePlant(mass_scale=1.3)
    m0, m1 = plant.mjmodel, heavy.mjmodel
    assert m1.body_subtreemass[1] == pytest.approx(1.3 * m0.body_subtreemass[1], rel=1e-12)
    np.testing.assert_allclose(m1.body_inertia, 1.3 * m0.body_inertia, rtol=1e-12)
    assert heavy.params == plant.params
    x0 = np.array([1.0, 2.0, 0.3, 0.2, 0.0, 4.0, 0.1])
    heavy.reset(x0, np.zeros(2))
    plant.reset(x0, np.zeros(2))
    np.testing.assert_allclose(heavy.mjdata.subtree_com[1], plant.mjdata.subtree_com[1], atol=1e-9)


def test_speed_servo_tracks_v_dot(plant: MujocoMotorcyclePlant) -> None:
    t, x = _run(plant, [0, 0, 0, 0, 0, 5.0, 0], [0.5, 0], 1.0)
    assert plant.failure() is None and t[-1] == pytest.approx(1.0)
    assert x[-1, 5] == pytest.approx(5.5, abs=0.05)  # measured 5.5015
    np.testing.assert_allclose(x[:, 5], 5.0 + 0.5 * t, atol=0.01)


def test_payload_moves_the_true_centre_of_mass_and_not_the_nominal_model(
    plant: MujocoMotorcyclePlant,
) -> None:
    loaded = MujocoMotorcyclePlant(payload_kg=50.0, payload_pos=(0.35, 0.0, 0.6))
    assert loaded.params == plant.params  # the controller's model: measured unloaded
    assert loaded.gyro_kappa == plant.gyro_kappa
    assert float(np.sum(loaded.mjmodel.body_mass)) == pytest.approx(250.0)
    p, q = plant.params, loaded.true_params
    # The composite centre of mass of 200 kg at (b, h) and 50 kg at (0.35, 0.3 + 0.6).
    assert q.h == pytest.approx((200 * p.h + 50 * 0.9) / 250, abs=1e-9)
    assert q.b == pytest.approx((200 * p.b + 50 * 0.35) / 250, abs=1e-9)
    assert q.p == pytest.approx(p.p)
    assert "payload" in loaded.body_names and "payload" not in plant.body_names


def test_steering_servo_tracks_delta_dot(plant: MujocoMotorcyclePlant) -> None:
    # A steering ramp at 0.1 rad/s for 0.3 s on an upright bike: delta follows the integral.
    t, x = _run(plant, [0, 0, 0, 0, 0, 3.0, 0], [0, 0.1], 0.3)
    np.testing.assert_allclose(x[:, 6], 0.1 * t, atol=2e-3)


def test_steady_turn_matches_the_paper_model(plant: MujocoMotorcyclePlant) -> None:
    """At the quasi-static lean of a 20 m circle, yaw rate and roll match eq. 7.68-7.71."""
    p = plant.params
    sigma, v = 1.0 / 20.0, 5.0
    phi, delta = lean_for_turn(sigma, v, p), np.arctan(p.p * sigma)
    t, x = _run(plant, [0, 0, 0, phi, 0, v, delta], [0, 0], 0.2)
    psi_dot = np.diff(x[:, 2]) / np.diff(t)
    np.testing.assert_allclose(psi_dot, v * sigma, rtol=0.01)
    assert np.abs(x[:, 3] - phi).max() < 5e-3  # measured 7e-4 (unstable mode, slow drift)


def test_model_terms_explain_the_roll_balance_of_a_steady_turn(
    plant: MujocoMotorcyclePlant,
) -> None:
    """Started at the model's lean for a 20 m circle at 5 m/s, the plant's roll accelerates
    at 0.109 rad/s^2 with the seed's model (the lean is short of what gyroscopics and crown
    need) and at -0.008 with kappa = gyro + crown, lean-steer on."""
    p, sigma, v = plant.params, 1.0 / 20.0, 5.0

    def roll_acceleration(kappa: float) -> float:
        q = dataclasses.replace(p, kappa=kappa, lean_steer=True)
        phi = lean_for_turn(sigma, v, q)
        t, x = _run(plant, [0, 0, 0, phi, 0, v, np.arctan(p.p * sigma * np.cos(phi))], [0, 0], 0.3)
        return 2.0 * float(np.polyfit(t, x[:, 3] - phi, 2)[0])

    seed = roll_acceleration(0.0)
    terms = roll_acceleration(plant.gyro_kappa + plant.crown_kappa)
    assert seed > 0.08  # the bike falls out of the seed's lean, towards upright
    assert abs(terms) < 0.1 * seed
    assert plant.gyro_kappa == pytest.approx(0.0424, abs=1e-4)
    assert plant.crown_kappa == pytest.approx(0.03**2 / 0.3 / (p.h - 0.03**2 / 0.3))


def test_planar_velocity_is_the_contact_point_rate(plant: MujocoMotorcyclePlant) -> None:
    p = plant.params
    plant.reset(
        np.array([0, 0, 0.3, lean_for_turn(0.1, 4.0, p), 0, 4.0, np.arctan(0.1 * p.p)]), np.zeros(2)
    )
    plant.advance(np.zeros(2), 0.05)
    x0, v0 = plant.state(), plant.planar_velocity()
    plant.advance(np.zeros(2), 0.001)
    x1, v1 = plant.state(), plant.planar_velocity()
    np.testing.assert_allclose((x1[:2] - x0[:2]) / 0.001, 0.5 * (v0 + v1), atol=2e-3)
    assert np.hypot(*v0) == pytest.approx(x0[5], rel=1e-3)


def test_tyre_contacts_carry_the_tyres_own_time_constant(plant: MujocoMotorcyclePlant) -> None:
    # MuJoCo mixes the solref of the two geoms of a contact: with the ground at its default
    # 0.02 s and the tyres at 4 ms the contact had 12 ms, and on the 20 m circle the frame
    # ran 1.45 mrad off its path's heading (tyre creep); 2 ms on both: 0.14 mrad.
    import mujoco

    m, d = plant.mjmodel, plant.mjdata
    plant.reset(np.array([0, 0, 0, 0, 0, 5.0, 0]), np.zeros(2))
    plant.advance(np.zeros(2), 0.05)
    tyre = m.geom_solref[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "rear_tyre")]
    assert d.ncon == 2
    for c in d.contact[: d.ncon]:
        np.testing.assert_array_equal(c.solref, tyre)
    assert tyre[0] == pytest.approx(2 * m.opt.timestep)


def test_determinism_bit_identical(plant: MujocoMotorcyclePlant) -> None:
    x0 = [0.5, -0.2, 0.1, 0.02, 0.05, 5.0, 0.01]
    u = [0.3, -0.05]
    _, a = _run(plant, x0, u, 1.0)
    pa = plant.body_poses()
    _, b = _run(plant, x0, u, 1.0)
    other = MujocoMotorcyclePlant()
    _, c = _run(other, x0, u, 1.0)
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert np.array_equal(pa[0], other.body_poses()[0])


def test_ground_touch_is_a_failure(plant: MujocoMotorcyclePlant) -> None:
    # Keep going after the roll limit: a non-tyre geom reaches the ground at about 1.2 rad.
    plant.reset(np.array([0, 0, 0, 0, 0.05, 5.0, 0]), np.zeros(2))
    while plant.time < 4.0:
        why = plant.failure()
        if why is not None and why.reason.endswith(" touched the ground"):
            break
        plant.advance(np.zeros(2), 0.002)
    assert why is not None and why.status == "fell" and why.reason.endswith(" touched the ground")
    assert why.reason.split()[0] not in ("rear_tyre", "front_tyre", "ground")
    assert 1.1 < abs(plant.state()[3]) < 1.3
    plant.reset(np.zeros(7), np.zeros(2))
    assert plant.failure() is None
    plant.mjdata.qvel[0] = np.nan
    assert plant.failure() == PlantFailure("diverged", "state is not finite")


def test_a_huge_command_is_a_divergence_logged_without_a_log_file(
    plant: MujocoMotorcyclePlant,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    # A finite but absurd steering rate: MuJoCo ignores such a ctrl and warns; the plant
    # must say so rather than go on from a state the command never produced.
    monkeypatch.chdir(tmp_path)
    plant.reset(np.array([0, 0, 0, 0, 0, 5.0, 0]), np.zeros(2))
    with caplog.at_level(logging.WARNING, logger="mujoco"):
        plant.advance(np.array([0.0, 1e200]), DT)
    why = plant.failure()
    assert why is not None and why.status == "diverged" and "BADCTRL" in why.reason
    assert any("CTRL" in r.getMessage() for r in caplog.records)
    assert list(tmp_path.iterdir()) == []  # no MUJOCO_LOG.TXT
    plant.reset(np.zeros(7), np.zeros(2))
    assert plant.failure() is None  # the warning counters start again at a reset


def test_trail_and_head_angle(plant: MujocoMotorcyclePlant) -> None:
    trail, lam = 0.08, 0.4
    tilted = MujocoMotorcyclePlant(trail=trail, head_angle=lam)
    m, d = tilted.mjmodel, tilted.mjdata
    tilted.reset(np.zeros(7), np.zeros(2))
    j = m.joint("steer").id
    axis, anchor = d.xaxis[j], d.xanchor[j]
    assert np.arccos(axis[2]) == pytest.approx(lam, abs=1e-12)
    assert axis[0] < 0.0  # the top of the axis leans back
    ground = anchor - (anchor[2] / axis[2]) * axis
    front = ground_contact(
        d.xpos[m.body("front_wheel").id], d.xmat[m.body("front_wheel").id].reshape(3, 3)[:, 1]
    )
    # Trail: the axis meets the ground `trail` ahead of the front contact (up to the sink).
    assert ground[0] - front[0] == pytest.approx(trail, abs=5e-4)
    assert tilted.params.p == pytest.approx(plant.params.p, abs=1e-9)
    assert isinstance(tilted.params, MotorcycleParams)
