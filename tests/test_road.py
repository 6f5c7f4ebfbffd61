"""The road under the MuJoCo plants (issue 20): bumps and ice patches placed along the
reference path (harness/plants/road.py), and a sensor bias.

Physics checks: a wheel rolling slowly over a bump of height h rises by h (5 %); the run
is bit-identical to the flat road's until the wheel reaches the bump; inside an ice patch
MuJoCo's contact carries the patch's friction and the tyre touches the patch alone,
outside it the ground's; the caster keeps its own (frictionless) contact on ice. Bad input
is refused before any simulation, naming the field. Interpreted backend (the same kernels).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import unimoto
from unimoto.harness.cli import main
from unimoto.harness.plants.motorcycle import MujocoMotorcyclePlant
from unimoto.harness.plants.road import bump_geom, ice_geom
from unimoto.harness.plants.unicycle import MujocoUnicyclePlant
from unimoto.harness.scenario import load_named
from unimoto.models.errors import ScenarioError

SLOW = ["duration=8", "initial_error={}"]  # unicycle_circle: R = 5 m at 1 m/s
BUMP = "{kind: bump, at: 3.0, height: 0.02, length: 0.6, width: 1.0}"


def _contacts(m: mujoco.MjModel, d: mujoco.MjData) -> list[tuple[str, str, np.ndarray]]:
    """(geom, geom, friction (5,)) of each active contact, the two names sorted."""
    out = []
    for c in d.contact[: d.ncon]:
        a, b = (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in (c.geom1, c.geom2))
        lo, hi = sorted((a, b))
        out.append((lo, hi, np.array(c.friction)))
    return out


def test_a_wheel_rolling_over_a_bump_rises_by_its_height() -> None:
    flat = unimoto.run("unicycle_circle", overrides=SLOW, backend="interpreted")
    bumped = unimoto.run(
        "unicycle_circle", overrides=[*SLOW, f"disturbance.perturbations=[{BUMP}]"],
        backend="interpreted",
    )  # fmt: skip
    for wheel in (1, 2):  # body_pos rows: chassis, wheel_left, wheel_right
        rise = bumped.arrays["body_pos"][:, wheel, 2] - flat.arrays["body_pos"][:, wheel, 2]
        # Measured: 0.99985 h for both wheels (the bump spans the track).
        assert rise.max() == pytest.approx(0.02, rel=0.05)
    # Before the wheel reaches the bump the road changes no bit (measured: step 241 of
    # 801, t = 2.41 s, the chord's start 2.7 m along less the wheel's reach).
    differ = np.flatnonzero(np.any(bumped.arrays["x"] != flat.arrays["x"], axis=1))
    assert 200 < differ[0] < 270
    assert np.array_equal(bumped.arrays["x"][: differ[0]], flat.arrays["x"][: differ[0]])
    placed = bumped.metrics["perturbations"][0]["placed"]
    assert np.hypot(placed["x"] - flat.arrays["x_ref"][300, 0],
                    placed["y"] - flat.arrays["x_ref"][300, 1]) < 0.02  # fmt: skip


def test_the_bumps_cylinder_stands_its_height_over_its_chord() -> None:
    g = bump_geom("road_0", 2.0, 1.0, 0.3, height=0.05, length=1.2, width=2.0)
    radius, half = g.size[0], 0.6
    assert g.pos[2] + radius == pytest.approx(0.05, rel=1e-12)  # the crest
    assert g.pos[2] + np.sqrt(radius**2 - half**2) == pytest.approx(0.0, abs=1e-12)  # chord


def test_an_ice_patch_carries_its_friction_inside_and_the_ground_outside() -> None:
    """The motorcycle standing with its rear wheel over a patch of mu 0.2 and its front
    wheel off it: the rear tyre's contact with the ground has friction 0.2, the front
    one's the ground's 1 (torsional and rolling terms the ground's in both); each tyre
    has one contact, with the ground plane."""
    road = (ice_geom("road_0", -1.0, 0.0, 0.0, length=1.5, width=2.0, mu=0.2),)
    plant = MujocoMotorcyclePlant(road=road)
    x0 = np.zeros(7)
    x0[5] = 3.0
    plant.reset(x0, np.zeros(2))
    plant.advance(np.zeros(2), 0.05)
    got = _contacts(plant.mjmodel, plant.mjdata)
    assert sorted((a, b) for a, b, _ in got) == [("front_tyre", "ground"), ("ground", "rear_tyre")]
    friction = {(a, b): f for a, b, f in got}
    ground = np.array(plant.mjmodel.geom_friction[0])
    assert np.array_equal(friction[("ground", "rear_tyre")][:3], [0.2, 0.2, ground[1]])
    assert np.array_equal(friction[("front_tyre", "ground")][:3], [1.0, 1.0, ground[1]])
    # Off the ice again (the bike rolled on past it), the rear tyre has the ground's mu.
    plant.advance(np.zeros(2), 0.6)
    assert plant.mjdata.xpos[2, 0] > 0.5 + 0.3  # the rear wheel's centre past the patch
    got = _contacts(plant.mjmodel, plant.mjdata)
    assert all(f[0] == 1.0 for _, _, f in got) and len(got) == 2


def test_on_ice_the_robots_tyres_slip_and_its_caster_stays_frictionless() -> None:
    road = (ice_geom("road_0", -1.0, 0.0, 0.0, length=2.0, width=2.0, mu=0.05),)
    flat, iced = MujocoUnicyclePlant(), MujocoUnicyclePlant(road=road)
    for plant in (flat, iced):
        plant.reset(np.zeros(3), np.array([0.5, 0.0]))
        plant.advance(np.array([0.5, 0.5]), 0.3)  # turning: the tyres carry a side force
    m, d = iced._m, iced._d  # noqa: SLF001 - the test reads MuJoCo's contacts
    got = _contacts(m, d)
    assert sorted(b for _, b, _ in got) == ["ground", "tyre_left", "tyre_right"]
    for a, b, f in got:
        # The caster keeps its own parameters (priority 1 against the ground's 0); MuJoCo
        # floors a zero friction at mjMINMU = 1e-5.
        assert f[0] == (0.05 if b.startswith("tyre_") else 1e-5), (a, b)
    # The ice changes the motion: the turn is not the flat road's.
    assert not np.array_equal(d.qpos[:3], flat._d.qpos[:3])  # noqa: SLF001


@pytest.mark.parametrize(
    ("override", "field", "why"),
    [
        ("[{kind: bump, at: 500, height: 0.05}]", "disturbance.perturbations.0.at", "off the map"),
        ("[{kind: ice, at: 3, length: 2, mu: 1.5}]", "disturbance.perturbations.0.mu", "1"),
        ("[{kind: bump, at: 3, height: 0}]", "disturbance.perturbations.0.height", "0"),
        ("[{kind: sensor_bias, offset: 0.1, start: 0.005}]", "perturbations.0.start", "whole"),
        (
            "[{kind: roughness, at: 3, length: 0.1, wavelength: 0.3, amplitude: 0.01}]",
            "disturbance.perturbations.0",
            "0 bumps",
        ),
        ("[{kind: sensor_bias, offset: 0.1, channels: [v]}]", "perturbations.0.channels", "v"),
    ],
)
def test_bad_road_and_bias_are_refused_before_any_run(
    override: str, field: str, why: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["run", "unicycle_hinf_hinfkf", "--out", str(tmp_path),
                 "--set", f"disturbance.perturbations={override}"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and field in err and why in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_the_model_plant_refuses_the_road() -> None:
    with pytest.raises(ScenarioError, match="plant.kind model cannot take a bump"):
        load_named("unicycle_circle_onref_model", [f"disturbance.perturbations=[{BUMP}]"])


def test_a_sensor_bias_offsets_its_channel_over_its_window_only() -> None:
    common = ["duration=1", "estimator.rate_hz=null"]
    bias = "{kind: sensor_bias, offset: 0.3, start: 0.2, duration: 0.3, channels: [y]}"
    base = unimoto.run("unicycle_hinf_hinfkf", overrides=common, backend="interpreted")
    out = unimoto.run(
        "unicycle_hinf_hinfkf", overrides=[*common, f"disturbance.perturbations=[{bias}]"],
        backend="interpreted",
    )  # fmt: skip
    # The first step the bias acts on, the state and the noise are still the unbiased
    # run's: the measured y is off by exactly the offset, x untouched.
    z0, z1 = base.arrays["z_meas"], out.arrays["z_meas"]
    assert np.array_equal(z1[:20], z0[:20], equal_nan=True)
    assert z1[20, 1] - z0[20, 1] == pytest.approx(0.3, abs=1e-12)
    assert z1[20, 0] == z0[20, 0]
    # Afterwards the estimate and the state move; the offset is in every sample of the
    # window and none after: z - x - noise is 0.3 inside, 0 outside.
    noise1 = z1[:, 1] - out.arrays["x"][:, 1]
    noise0 = z0[:, 1] - base.arrays["x"][:, 1]
    np.testing.assert_allclose((noise1 - noise0)[20:50], 0.3, atol=1e-12)
    np.testing.assert_allclose((noise1 - noise0)[50:100], 0.0, atol=1e-12)


def test_the_recording_draws_the_road(tmp_path: Path) -> None:
    """The .rrd holds each feature as a static world geom: the bump's cylinder with its
    crest `height` above the ground at `at` along the path, the ice's thin box over
    [at, at + length]."""
    from unimoto.harness.output.recording_read import read_static

    road = ("disturbance.perturbations=[{kind: bump, at: 3.0, height: 0.03, length: 0.5}, "
            "{kind: ice, at: 5.0, length: 2.0, mu: 0.3}]")  # fmt: skip
    unimoto.run("motorcycle_road", overrides=["duration=2", road], out_dir=tmp_path,
                backend="interpreted")  # fmt: skip
    rrd = tmp_path / "motorcycle_road.rrd"
    # The lane change runs straight along x for its first metres.
    (c,) = read_static(rrd, "/world/static/road_0", "Transform3D:translation")
    (radius,) = read_static(rrd, "/world/static/road_0", "Cylinders3D:radii")
    assert c[0] == pytest.approx(3.0, abs=1e-3) and c[2] + radius == pytest.approx(0.03, abs=1e-6)
    (b,) = read_static(rrd, "/world/static/road_1", "Transform3D:translation")
    (half,) = read_static(rrd, "/world/static/road_1", "Boxes3D:half_sizes")
    assert b[0] - half[0] == pytest.approx(5.0, abs=1e-3) and half[0] == pytest.approx(1.0)


ROUGH = "{kind: roughness, at: 3.0, length: 1.5, wavelength: 0.3, amplitude: 0.02, width: 1.0}"


def test_a_rough_stretch_is_seeded_its_own_stream_and_raises_the_wheel_by_its_top() -> None:
    """Five bumps of chord 0.3 m side by side, heights in [0.05, 1] x amplitude from the
    stretch's own stream (child 3 + i of the seed's SeedSequence, whatever comes before
    it); a slow wheel over them rises by the highest (5 %; measured 1.0001)."""
    from unimoto.harness.build import build

    def heights(overrides: list[str]) -> np.ndarray:
        scn = load_named("unicycle_circle", [*SLOW, *overrides])
        road = build(scn).road
        return np.array([g.pos[2] + g.size[0] for g in road if g.name.startswith("road_1_")])

    after_gust = heights([f"disturbance.perturbations=[{{kind: gust, body: chassis}}, {ROUGH}]"])
    after_bump = heights([f"disturbance.perturbations=[{BUMP}, {ROUGH}]"])
    other_seed = heights(["seed=5", f"disturbance.perturbations=[{BUMP}, {ROUGH}]"])
    assert len(after_gust) == 5 and np.array_equal(after_gust, after_bump)
    assert not np.array_equal(after_bump, other_seed)
    assert np.all((after_gust >= 0.05 * 0.02 - 1e-15) & (after_gust <= 0.02))
    flat = unimoto.run("unicycle_circle", overrides=SLOW, backend="interpreted")
    over = [*SLOW, f"disturbance.perturbations=[{ROUGH}]"]
    rough = unimoto.run("unicycle_circle", overrides=over, backend="interpreted")
    top = max(rough.metrics["perturbations"][0]["heights"])
    for wheel in (1, 2):
        rise = rough.arrays["body_pos"][:, wheel, 2] - flat.arrays["body_pos"][:, wheel, 2]
        assert rise.max() == pytest.approx(top, rel=0.05)
