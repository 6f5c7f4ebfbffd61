"""Perturbations of the true plant (issue 20): pushes, sensor latency, dropout, outliers.

Physics checks: a push of impulse J on a free body changes its momentum by J; a latency of
k control periods shifts the measured series by exactly k samples; the random faults are
deterministic per seed and draw from their own streams. Bad input is refused with one line
naming the field. All on the interpreted backend (the same kernels as the compiled one).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import unimoto
from unimoto.harness import perturbations
from unimoto.harness.build import build
from unimoto.harness.cli import main
from unimoto.harness.loop import _Loop
from unimoto.harness.output.describe import describe_metrics
from unimoto.harness.pipeline import stages
from unimoto.harness.pipeline.records import sensors_record
from unimoto.harness.plants.forces import apply_forces
from unimoto.harness.plants.geometry import body_names
from unimoto.harness.scenario import BODIES, load_named
from unimoto.harness.sensors import Sensors as SensorSet
from unimoto.harness.shipped import mjcf_path
from unimoto.models.errors import ScenarioError
from unimoto.models.unicycle import unicycle_model

FREE_BODY = """
<mujoco>
  <option timestep="0.001" gravity="0 0 0"/>
  <worldbody>
    <body name="box" pos="0 0 1">
      <freejoint/>
      <geom type="box" size="0.2 0.1 0.05" mass="7.5" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
"""

PUSH = "{kind: push, body: chassis, impulse: [3, -20, 0], start: 1.0, duration: 0.05}"


def test_push_changes_a_free_bodys_momentum_by_its_impulse() -> None:
    """m (v1 - v0) = J = F T over the push's T / h physics steps (within 1 %: exact here)."""
    m = mujoco.MjModel.from_xml_string(FREE_BODY)
    d = mujoco.MjData(m)
    scn = load_named(
        "unicycle_circle",
        ["disturbance.perturbations=[" + PUSH.replace("chassis", "wheel_left") + "]"],
    )
    # The box stands in for wheel_left (body 1 of this model: its name list is the box's).
    fr = perturbations.forces_record(
        scn.disturbance.perturbations,
        perturbations.streams(0, 1)[perturbations.BASE_STREAMS :],
        xfrc=d.xfrc_applied,
        body_names=("wheel_left",),
        timestep=0.001,
        per_period=10,
        n_steps=200,
        applied=np.zeros((201, 6)),
    )
    mass = float(m.body_mass[1])
    p0 = mass * d.qvel[:3].copy()
    for _ in range(2000):
        apply_forces(fr)
        mujoco.mj_step(m, d)
    dp = mass * d.qvel[:3] - p0
    J = np.array([3.0, -20.0, 0.0])
    assert np.allclose(dp, J, rtol=0.01, atol=0.01 * np.linalg.norm(J))
    assert np.max(np.abs(dp - J)) < 1e-9  # semi-implicit Euler delivers sum h F exactly
    assert np.all(d.xfrc_applied == 0.0)  # switched off after its window
    # d(t): 5 periods of F = J / T, nothing else; its integral is J.
    on = np.flatnonzero(np.any(fr.applied != 0.0, axis=1))
    assert list(on) == [100, 101, 102, 103, 104]
    assert np.allclose(fr.applied.sum(axis=0)[:3] * 0.01, J, rtol=1e-12)


def test_a_pushed_unicycle_records_its_disturbance() -> None:
    out = unimoto.run(
        "unicycle_circle",
        overrides=["duration=2", f"disturbance.perturbations=[{PUSH}]"],
        backend="interpreted",
    )
    d = out.arrays["d_wrench"]
    assert d.shape == (201, 6)
    assert np.allclose(d.sum(axis=0)[:3] * 0.01, [3.0, -20.0, 0.0], rtol=1e-12)
    assert np.flatnonzero(d[:, 1]).tolist() == [100, 101, 102, 103, 104]
    (listed,) = out.metrics["perturbations"]
    assert listed["kind"] == "push" and listed["impulse"] == [3.0, -20.0, 0.0]
    base = unimoto.run("unicycle_circle", overrides=["duration=2"], backend="interpreted")
    # Before the push the runs are the same bits; after it the robot is off the other's path.
    assert np.array_equal(out.arrays["x"][:101], base.arrays["x"][:101])
    assert np.max(np.abs(out.arrays["x"][110:, 1] - base.arrays["x"][110:, 1])) > 1e-3


def test_bodies_table_is_the_mjcf_s() -> None:
    for vehicle in ("unicycle", "motorcycle"):
        m = mujoco.MjModel.from_xml_path(str(mjcf_path(f"{vehicle}.xml")))
        assert body_names(m) == BODIES[vehicle]


def _sensors(n_steps: int, lag: int) -> stages.Sensors:
    model = unicycle_model()
    ss = SensorSet.build(model, ["x", "y", "theta"], [0.1, 0.2, 0.05], None, 10.0)
    rng = np.random.default_rng(7)
    s = sensors_record(ss, n_steps, rng, np.random.default_rng(8), 3)
    depth = lag + 1
    return s._replace(lag=np.full(3, lag, dtype=np.int64), buf=np.zeros((depth, 3)))


@pytest.mark.parametrize("lag", [1, 3, 7])
def test_latency_shifts_the_measured_series_by_exactly_k_samples(lag: int) -> None:
    n = 40
    xs = np.column_stack([np.arange(n) * 0.5, np.sin(np.arange(n)), np.arange(n) * 0.3 - 3.0])
    s0, sk = _sensors(n, 0), _sensors(n, lag)
    z0 = [stages.measure(k, s0, xs[k].copy()) for k in range(n)]
    zk = [stages.measure(k, sk, xs[k].copy()) for k in range(n)]
    for k in range(n):
        if k < lag:
            assert len(zk[k][0]) == 0  # nothing measured yet
        else:
            assert np.array_equal(zk[k][0], z0[k - lag][0])  # bit for bit
            assert np.array_equal(zk[k][1], z0[k - lag][1])


def test_latency_in_a_run_delivers_the_state_of_k_periods_before() -> None:
    """z_meas[k] - noise[k - 3] std = x[k - 3] (the measured rows of the run's own arrays)."""
    common = ["duration=1", "estimator.rate_hz=null"]
    lat = "disturbance.perturbations=[{kind: sensor_latency, delay: 0.03}]"
    out = unimoto.run("unicycle_hinf_hinfkf", overrides=[*common, lat], backend="interpreted")
    scn = load_named("unicycle_hinf_hinfkf", common)
    idx = [scn.state_names.index(c) for c in scn.estimator.measure if c in scn.state_names]  # type: ignore[union-attr]
    std = np.array(scn.estimator.noise_std)[: len(idx)]  # type: ignore[union-attr]
    noise = np.random.default_rng(perturbations.streams(scn.seed, 1)[0]).standard_normal(
        (100, len(idx))
    )
    z, x = out.arrays["z_meas"], out.arrays["x"]
    assert np.all(np.isnan(z[:3, idx]))
    for k in range(3, 100):
        v = x[k - 3, idx] + noise[k - 3] * std
        assert np.allclose(z[k, idx], v, rtol=0, atol=1e-12)


def _loop(overrides: list[str]) -> _Loop:
    scn = load_named("unicycle_hinf_hinfkf", ["duration=2", *overrides])
    return _Loop(scn, build(scn), "interpreted", None)


DROP = "{kind: dropout, probability: 0.3, windows: [[0.5, 0.2]], channels: [x]}"
OUTL = "{kind: outliers, rate: 0.1, size: 2.0}"


def test_dropout_and_outliers_are_seeded_and_their_own_streams() -> None:
    base = _loop([])
    one = _loop([f"disturbance.perturbations=[{DROP}]"])
    again = _loop([f"disturbance.perturbations=[{DROP}]"])
    two = _loop([f"disturbance.perturbations=[{DROP}, {OUTL}]"])
    other_seed = _loop(["seed=1", f"disturbance.perturbations=[{DROP}]"])
    # The loop's own streams do not move when perturbations are added.
    for lp in (one, two):
        assert np.array_equal(lp.sensors.noise, base.sensors.noise)
        assert np.array_equal(lp.sensors.in_noise, base.sensors.in_noise)
        assert np.array_equal(lp.run.u_noise, base.run.u_noise)
    # Deterministic per seed; adding the outliers changes none of the dropout's draws.
    assert np.array_equal(one.sensors.drop, again.sensors.drop)
    assert np.array_equal(two.sensors.drop, one.sensors.drop)
    assert not np.array_equal(other_seed.sensors.drop, one.sensors.drop)
    drop = one.sensors.drop
    assert drop[50:70, 0].all() and not drop[:, 1:].any()  # the window, on x only
    assert abs(drop[:, 0].mean() - (0.3 * 180 + 20) / 200) < 0.1
    assert not base.sensors.drop.any() and not np.any(base.sensors.extra)
    extra = two.sensors.extra
    assert set(np.unique(extra)) <= {-2.0, 0.0, 2.0}
    assert 0.05 < np.mean(extra != 0.0) < 0.15
    # The outliers' draws are child 3 + 1 of the seed's SeedSequence, whatever comes first.
    alone = _loop([f"disturbance.perturbations=[{{kind: gust, body: chassis}}, {OUTL}]"])
    assert np.array_equal(alone.sensors.extra, extra)


def test_a_dropout_run_measures_nothing_in_its_window() -> None:
    drop = "{kind: dropout, windows: [[0.5, 0.2]]}"
    out = unimoto.run(
        "unicycle_hinf_hinfkf",
        overrides=["duration=1", "estimator.rate_hz=null", f"disturbance.perturbations=[{drop}]"],
        backend="interpreted",
    )
    z = out.arrays["z_meas"]
    assert np.all(np.isnan(z[50:70])) and np.all(np.isfinite(z[70:99, :2]))


@pytest.mark.parametrize(
    ("override", "field"),
    [
        ("[{kind: push, body: seat, impulse: [0, 1, 0]}]", "disturbance.perturbations.0.body"),
        ("[{kind: push, body: chassis, duration: 0.0505}]", "perturbations.0.duration"),
        ("[{kind: gust, body: chassis, start: 50}]", "disturbance.perturbations.0.start"),
        ("[{kind: sensor_latency, delay: 0.015}]", "disturbance.perturbations.0.delay"),
        ("[{kind: dropout, windows: [[0.5, 0.001]]}]", "disturbance.perturbations.0.windows"),
        ("[{kind: outliers, rate: 0.1, size: 1, channels: [v]}]", "perturbations.0.channels"),
        ("[{kind: wind}]", "disturbance.perturbations.0.kind"),
        ("[{kind: actuator_latency, delay: 0.025}]", "disturbance.perturbations.0.delay"),
        ("[{kind: actuator_weak, gain: 0.5, channels: [x]}]", "perturbations.0.channels"),
        ("[{kind: actuator_stuck, start: 50}]", "disturbance.perturbations.0.start"),
        ("[{kind: actuator_stuck, duration: 0.005}]", "disturbance.perturbations.0.duration"),
    ],
)
def test_bad_perturbations_are_refused_naming_the_field(
    override: str, field: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        load_named("unicycle_hinf_hinfkf", [f"disturbance.perturbations={override}"])
    code = main(["run", "unicycle_hinf_hinfkf", "--out", "/nonexistent/never",
                 "--set", f"disturbance.perturbations={override}"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and field in err


def test_the_model_plant_refuses_a_push_and_takes_a_latency() -> None:
    with pytest.raises(ScenarioError, match="plant.kind model cannot take a push"):
        load_named("unicycle_circle_onref_model", [f"disturbance.perturbations=[{PUSH}]"])
    scn = load_named(
        "unicycle_circle_onref_model",
        [
            "estimator={kind: ekf, measure: [x, y], noise_std: [0.01, 0.01]}",
            "disturbance.perturbations=[{kind: sensor_latency, delay: 0.02}]",
        ],
    )
    assert scn.disturbance.perturbations[0].kind == "sensor_latency"


def test_the_delivered_l2_gain_is_the_ratio_of_the_recorded_norms() -> None:
    """metrics["l2_gain"] (harness/output/l2_gain.py) recomputed from the arrays: ||d|| of a
    push of impulse J over T is |J| / sqrt(T) (a constant force J / T held T seconds), and
    each window's and the run's gain is ||e||_Q / ||d|| over its periods, e paired with
    the d that led to it. Two pushes: two windows, split at the second push."""
    second = "{kind: push, body: chassis, impulse: [0, 10, 0], start: 1.5, duration: 0.02}"
    out = unimoto.run(
        "unicycle_circle",
        overrides=["duration=2", f"disturbance.perturbations=[{PUSH}, {second}]"],
        backend="interpreted",
    )
    g = out.metrics["l2_gain"]
    a = out.arrays
    q = np.array([10.0, 10.0, 10.0])  # unicycle_circle's controller.q
    model = unicycle_model()
    e = model.error(a["x"][1:], a["x_ref"][1:])
    we, d2, dt = np.sum(q * e * e, axis=1), np.sum(a["d_wrench"][:-1] ** 2, axis=1), 0.01
    j1, j2 = np.hypot(3.0, 20.0), 10.0
    assert g["run"]["d"] == pytest.approx(np.hypot(j1 / np.sqrt(0.05), j2 / np.sqrt(0.02)))
    assert g["run"]["d"] == pytest.approx(np.sqrt(d2.sum() * dt), rel=1e-12)
    assert g["run"]["e_Q"] == pytest.approx(np.sqrt(we.sum() * dt), rel=1e-12)
    assert g["run"]["gain"] == pytest.approx(g["run"]["e_Q"] / g["run"]["d"], rel=1e-12)
    w1, w2 = g["windows"]
    assert (w1["start"], w1["end"], w2["start"], w2["end"]) == (1.0, 1.5, 1.5, 2.0)
    assert w1["d"] == pytest.approx(j1 / np.sqrt(0.05), rel=1e-12)
    assert w2["d"] == pytest.approx(j2 / np.sqrt(0.02), rel=1e-12)
    assert w1["e_Q"] == pytest.approx(np.sqrt(we[100:150].sum() * dt), rel=1e-12)
    assert w2["gain"] == pytest.approx(np.sqrt(we[150:200].sum() * dt) / w2["d"], rel=1e-12)
    assert g["rho"] == 10.0 and g["q"] == [10.0, 10.0, 10.0]
    # `unimoto inspect` lists both pushes and the gains (harness/output/describe.py).
    lines = describe_metrics(out.metrics)
    i = lines.index("perturbations: 2")
    assert lines[i + 1].startswith("  - push body=chassis start=1 impulse=[3, -20, 0]")
    assert lines[i + 3] == (f"l2 gain (||e||_Q / ||d||): run {g['run']['gain']:.4g}  (rho 10)")
    assert lines[i + 5].startswith("  - push #1 [1.5, 2] s: ")
    # Without forces there is no figure to give.
    assert (
        "l2_gain"
        not in unimoto.run(
            "unicycle_circle", overrides=["duration=0.5"], backend="interpreted"
        ).metrics
    )


def test_the_recording_draws_each_push_as_an_arrow_at_its_body(tmp_path) -> None:
    """The .rrd of a pushed run: /world/forces/p0 holds an arrow at the chassis's centre for
    exactly the samples the push acts at (t = 1.00 ... 1.04 s), along J (scaled to 1 m: the
    run's largest force), then a clear; the run's other arrays are untouched by it."""
    from unimoto.harness.output.recording_read import read_column, summarize

    out = unimoto.run(
        "unicycle_circle",
        overrides=["duration=1.5", f"disturbance.perturbations=[{PUSH}]"],
        out_dir=tmp_path,
        backend="interpreted",
    )
    rrd = tmp_path / "unicycle_circle.rrd"
    t, vec = read_column(rrd, "/world/forces/p0", "Arrows3D:vectors")
    _, org = read_column(rrd, "/world/forces/p0", "Arrows3D:origins")
    np.testing.assert_allclose(t, [1.0, 1.01, 1.02, 1.03, 1.04], atol=1e-9)
    J = np.array([3.0, -20.0, 0.0])
    np.testing.assert_allclose(vec, np.tile(J / np.linalg.norm(J), (5, 1)), rtol=1e-6)
    chassis = out.arrays["body_pos"][100:105, 0]
    np.testing.assert_allclose(org, chassis, rtol=0, atol=1e-6)  # float32 in the file
    assert summarize(rrd).rows["/world/forces/p0"] == 6  # five arrows and the clear


MODEL_RUN = ["duration=1", "plant.kind=model"]


def _faulty(perts: str) -> unimoto.Outcome:
    return unimoto.run(
        "unicycle_circle",
        overrides=[*MODEL_RUN, f"disturbance.perturbations={perts}"],
        backend="interpreted",
    )


@pytest.mark.parametrize("lag", [1, 3])
def test_actuator_latency_applies_the_input_of_k_periods_before(lag: int) -> None:
    """u_applied (what the plant got) is the commanded u shifted by exactly k samples, and
    the reference's u at t = 0 (the plant's initial input) before the first k."""
    out = _faulty(f"[{{kind: actuator_latency, delay: {lag / 100}}}]")
    a = out.arrays
    np.testing.assert_array_equal(a["u_applied"][lag:-1], a["u"][: -1 - lag])
    np.testing.assert_array_equal(a["u_applied"][:lag], np.tile(a["u_ref"][0], (lag, 1)))
    assert np.all(np.isnan(a["u_applied"][-1]))  # the last sample applies nothing
    base = unimoto.run("unicycle_circle", overrides=MODEL_RUN, backend="interpreted")
    assert not np.array_equal(a["x"], base.arrays["x"])


def test_weak_and_stuck_actuators_act_over_their_windows_only() -> None:
    """omega at half strength over [0.2, 0.5) s, v stuck from 0.6 s to the end: exactly
    those samples differ from the command, and the stuck v holds what it applied at 0.59 s."""
    a = _faulty(
        "[{kind: actuator_weak, gain: 0.5, start: 0.2, duration: 0.3, channels: [omega]},"
        " {kind: actuator_stuck, start: 0.6, channels: [v]}]"
    ).arrays
    ua, u = a["u_applied"][:-1], a["u"][:-1]
    np.testing.assert_array_equal(ua[20:50, 1], 0.5 * u[20:50, 1])
    np.testing.assert_array_equal(ua[:20, 1], u[:20, 1])
    np.testing.assert_array_equal(ua[50:, 1], u[50:, 1])
    np.testing.assert_array_equal(ua[:60, 0], u[:60, 0])
    np.testing.assert_array_equal(ua[60:, 0], u[59, 0])
    assert np.any(u[60:, 0] != u[59, 0])  # the command moved; the actuator did not


def test_a_neutral_actuator_fault_changes_no_bit() -> None:
    """gain 1 over the whole run takes the faulty path (applied_input) and gives the plain
    run's states bit for bit: the path adds no arithmetic of its own."""
    a = _faulty("[{kind: actuator_weak, gain: 1.0}]").arrays
    base = unimoto.run("unicycle_circle", overrides=MODEL_RUN, backend="interpreted").arrays
    np.testing.assert_array_equal(a["x"], base["x"])
    np.testing.assert_array_equal(a["u_applied"][:-1], base["u"][:-1])


def _free_box_gust(gust: str, seed: int = 0, steps: int = 4000) -> tuple[np.ndarray, object]:
    """The free box of FREE_BODY under one gust (as wheel_left) for `steps` physics steps:
    its momentum change and the Forces record."""
    m = mujoco.MjModel.from_xml_string(FREE_BODY)
    d = mujoco.MjData(m)
    scn = load_named("unicycle_circle", [f"seed={seed}", f"disturbance.perturbations=[{gust}]"])
    fr = perturbations.forces_record(
        scn.disturbance.perturbations,
        perturbations.streams(seed, 1)[perturbations.BASE_STREAMS :],
        xfrc=d.xfrc_applied, body_names=("wheel_left",), timestep=0.001, per_period=10,
        n_steps=steps // 10, applied=np.zeros((steps // 10 + 1, 6)),
    )  # fmt: skip
    p0 = float(m.body_mass[1]) * d.qvel[:3].copy()
    for _ in range(steps):
        apply_forces(fr)
        mujoco.mj_step(m, d)
    return float(m.body_mass[1]) * d.qvel[:3] - p0, fr


def test_a_sine_gust_of_whole_periods_delivers_no_net_impulse() -> None:
    """F sin(2 pi f t) over 4 whole periods of 2 Hz: the momentum change is the sum of
    h F sin(2 pi f i h), zero to rounding, while the force reached its amplitude."""
    dp, fr = _free_box_gust(
        "{kind: gust, body: wheel_left, force: [0, 8, 0], start: 1.0, duration: 2.0,"
        " shape: sine, frequency: 2.0}"
    )
    assert np.max(np.abs(dp)) < 1e-9
    assert np.max(fr.scale) == pytest.approx(1.0, abs=1e-4)
    # d(t) of the first period after the start: the mean of 8 sin over its 10 steps.
    i = np.arange(10) * 0.001
    assert fr.applied[100, 1] == pytest.approx(np.mean(8.0 * np.sin(2 * np.pi * 2.0 * i)))


def test_a_random_gust_is_seeded_band_limited_and_its_own_stream() -> None:
    """The random wind: the same for a seed, another for another seed; unit variance and
    the low-pass's lag-1 correlation a = exp(-2 pi f h); and it draws from its own stream:
    a dropout before it in the list loses the same samples with or without it."""
    gust = (
        "{kind: gust, body: wheel_left, force: [0, 5, 0], start: 0.0, shape: random,"
        " frequency: 1.0}"
    )
    dp1, fr1 = _free_box_gust(gust, seed=4, steps=40000)
    dp2, fr2 = _free_box_gust(gust, seed=4, steps=40000)
    _, fr3 = _free_box_gust(gust, seed=5, steps=40000)
    np.testing.assert_array_equal(fr1.scale, fr2.scale)
    np.testing.assert_array_equal(dp1, dp2)
    assert not np.array_equal(fr1.scale, fr3.scale)
    g = fr1.scale[0]
    a = np.exp(-2 * np.pi * 1.0 * 0.001)
    assert np.corrcoef(g[:-1], g[1:])[0, 1] == pytest.approx(a, abs=1e-3)
    assert np.std(g) == pytest.approx(
        1.0, rel=0.25
    )  # 40 s of a 1 Hz process: ~40 correlation times
    drop = "{kind: dropout, probability: 0.2}"
    est = "estimator={kind: ekf, measure: [x, y], noise_std: [0.01, 0.01]}"
    runs = [
        _Loop(scn, build(scn), "interpreted", None)
        for scn in (
            load_named(
                "unicycle_circle", ["duration=1", est, f"disturbance.perturbations=[{drop}]"]
            ),
            load_named(
                "unicycle_circle",
                ["duration=1", est, f"disturbance.perturbations=[{drop}, {gust}]"],
            ),
        )
    ]
    np.testing.assert_array_equal(runs[0].sensors.drop, runs[1].sensors.drop)
