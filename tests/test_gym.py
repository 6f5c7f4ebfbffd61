"""unimoto.gym (issue 22): the environments against the loop they step.

The bridge: a policy through `step()` and the same policy as a controller object through
`unimoto.run` give the same arrays and metrics (1e-9 relative); seeding; Gymnasium's own
checker; the vector environments; bad arguments. Everything on the interpreted backend
(the same kernels, no compile), short durations.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import unimoto  # noqa: E402
import unimoto.gym  # noqa: E402
from tests.helpers import COMPILE, ROOT  # noqa: E402
from unimoto.harness.build import build  # noqa: E402
from unimoto.models.belief import Belief  # noqa: E402
from unimoto.models.errors import ScenarioError  # noqa: E402

UNI = "unimoto/Unicycle-v0"
MOTO = "unimoto/Motorcycle-v0"
FAST = {"backend": "interpreted"}


class Feedforward:
    """u = the reference's input u*(t): deterministic, no feedback."""

    def reset(self, u0: np.ndarray) -> None:
        pass

    def __call__(self, t: float, belief: Belief, ref: Any) -> np.ndarray:
        return np.asarray(ref.input(t), dtype=np.float64)


class Wrapped:
    """The scenario's own H-infinity controller as a plain policy object (no info)."""

    def __init__(self, scn: unimoto.Scenario) -> None:
        self.ctrl: Any = build(scn).controller
        self.ctrl.backend = "interpreted"

    def reset(self, u0: np.ndarray) -> None:
        self.ctrl.reset(u0)

    def __call__(self, t: float, belief: Belief, ref: Any) -> np.ndarray:
        return np.asarray(self.ctrl(t, belief, ref), dtype=np.float64)


def episode(env: Any, policy: Any, *, seed: int | None = None) -> tuple[float, int, dict]:
    """Run policy on env to the end: (return, steps, last info); the policy reads the
    state part of the observation (modes state and estimate: the first n entries)."""
    obs, info = env.reset(seed=seed)
    policy.reset(info["u_ref"])
    n, total, steps = env.unwrapped.model.n, 0.0, 0
    while True:
        u = policy(info["t"], Belief.exact(obs[:n]), env.unwrapped.reference)
        obs, r, term, trunc, info = env.step(u)
        total, steps = total + r, steps + 1
        if term or trunc:
            return total, steps, info


def assert_same_run(a: Any, b: Any) -> None:
    """Every array of two Outcomes, and every figure of their metrics, equal to 1e-9."""
    assert set(a.arrays) == set(b.arrays)
    for name in a.arrays:
        x, y = np.asarray(a.arrays[name]), np.asarray(b.arrays[name])
        assert x.shape == y.shape, name
        if x.dtype.kind == "f":
            np.testing.assert_allclose(y, x, rtol=1e-9, atol=0.0, equal_nan=True, err_msg=name)
        else:
            np.testing.assert_array_equal(y, x, err_msg=name)
    for key in ("status", "rmse", "late_rmse", "estimation_rmse", "max_abs_error", "sim_time_s"):
        assert (key in a.metrics) == (key in b.metrics), key
        if key in a.metrics:
            _close(a.metrics[key], b.metrics[key], key)


def _close(x: Any, y: Any, where: str) -> None:
    if isinstance(x, dict):
        assert set(x) == set(y), where
        for k in x:
            _close(x[k], y[k], f"{where}.{k}")
    elif isinstance(x, float):
        assert y == pytest.approx(x, rel=1e-9, abs=0.0), where
    else:
        assert x == y, where


@pytest.mark.parametrize(
    ("scenario", "mode"),
    [("unicycle_circle", "state"), ("motorcycle_lane_change", "estimate")],
)
def test_policy_through_step_equals_the_policy_as_a_plugin(scenario: str, mode: str) -> None:
    scn = unimoto.load_scenario(scenario, ["duration=3"])
    plugin = unimoto.run(scn, controller=Wrapped(scn), **FAST)
    env = gymnasium.make(
        UNI if scn.vehicle == "unicycle" else MOTO, scenario=scn, observation=mode, **FAST
    )
    _, steps, info = episode(env, Wrapped(scn), seed=scn.seed)
    assert (steps, info["status"], info["t"]) == (300, "ok", 3.0)
    assert plugin.status == "ok"
    assert_same_run(plugin, env.unwrapped.write())


def test_reset_seed_gives_the_seed_scenario_and_repeats(tmp_path: Path) -> None:
    sets = ["duration=1"]
    env = gymnasium.make(UNI, scenario="unicycle_hinf_hinfkf", overrides=sets, **FAST)
    first = [env.reset(seed=3)[0]]
    first += [env.step(env.unwrapped.reference.input(0.01 * k))[0] for k in range(100)]
    one = env.unwrapped.write(tmp_path)
    second = [env.reset(seed=3)[0]]
    second += [env.step(env.unwrapped.reference.input(0.01 * k))[0] for k in range(100)]
    np.testing.assert_array_equal(np.array(first), np.array(second))
    other = env.reset(seed=4)[0]
    assert not np.array_equal(other[:2], first[0][:2])  # another seed: other GPS noise
    seeded = unimoto.run(
        "unicycle_hinf_hinfkf", overrides=[*sets, "seed=3"], controller=Feedforward(), **FAST
    )
    assert_same_run(seeded, one)
    # The episode as a run: the three files, the metrics JSON of the same figures.
    metrics = json.loads(one.json_path.read_text())
    assert one.npz_path.exists() and one.rrd_path.exists()
    assert metrics["seed"] == 3 and metrics["status"] == "ok"
    assert metrics["rmse"] == pytest.approx(seeded.metrics["rmse"], rel=1e-12)


@pytest.mark.parametrize("mode", ["measured", "estimate", "state"])
@pytest.mark.parametrize(
    ("env_id", "scenario"), [(UNI, "unicycle_hinf_hinfkf"), (MOTO, "motorcycle_lane_change")]
)
def test_gymnasium_checker_passes(env_id: str, scenario: str, mode: str) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(
        env_id, scenario=scenario, overrides=["duration=0.2"], observation=mode, **FAST
    )
    check_env(env.unwrapped, skip_render_check=True)


def test_measured_observation_holds_slow_channels() -> None:
    """GPS at 10 Hz on a 100 Hz loop: fresh every 10th step, held between."""
    sets = [
        "duration=0.3",
        "estimator.measure=[x, y, theta]",
        "estimator.noise_std=[0.02, 0.02, 0.01]",
        "estimator.rate_hz=[10, 10, 100]",
    ]
    env = gymnasium.make(UNI, scenario="unicycle_hinf_hinfkf", overrides=sets, **FAST)
    obs, _ = env.reset(seed=0)
    k = len(env.unwrapped.scenario.estimator.measure)
    assert obs.shape == (2 * k,) and np.all(obs[k:] == 1.0)
    rows = [obs]
    for _ in range(12):
        rows.append(env.step(env.unwrapped.reference.input(0.0))[0])
    fresh = np.array(rows)[:, k:]
    np.testing.assert_array_equal(fresh[:, 0], [1.0 if i % 10 == 0 else 0.0 for i in range(13)])
    np.testing.assert_array_equal(fresh[:, 2], 1.0)
    z = np.array(rows)[:, 0]
    np.testing.assert_array_equal(z[1:10], z[0])  # held
    assert z[10] != z[0]


def test_measured_observation_follows_latency_and_dropout() -> None:
    """unicycle_latency (GPS 5 control periods late, 10 % dropped): no channel delivers
    before step 5; afterwards each fresh reading is the one the filter was given at that
    step (the run's z_meas), and a dropped or late one is held."""
    sets = [
        "duration=1.0",
        "disturbance.perturbations=[{kind: sensor_latency, delay: 0.05},"
        " {kind: dropout, probability: 0.1}]",
    ]
    env = gymnasium.make(UNI, scenario="unicycle_latency", overrides=sets, **FAST)
    obs, _ = env.reset(seed=2)
    rows = [obs]
    while True:
        obs, _, term, trunc, _ = env.step(env.unwrapped.reference.input(0.0))
        if term or trunc:
            break
        rows.append(obs)  # the last sample delivers nothing: not compared
    obs_rows = np.array(rows)
    z, fresh = obs_rows[:, :2], obs_rows[:, 2:]
    assert np.all(fresh[:5] == 0.0) and np.all(z[:5] == 0.0)
    a = env.unwrapped.episode().arrays
    measured = a.z_meas[: len(rows), :2]
    assert fresh[5:].sum() >= 0.8 * 2 * (len(rows) - 5)  # most delivered, some dropped
    assert 0 < (fresh[5:] == 0.0).sum()
    np.testing.assert_array_equal(z[fresh == 1.0], measured[fresh == 1.0])
    for k in range(1, len(rows)):
        held = fresh[k] == 0.0
        np.testing.assert_array_equal(z[k, held], z[k - 1, held])


def test_reward_is_minus_the_eq715_cost_of_the_step() -> None:
    env = gymnasium.make(
        UNI, scenario="unicycle_circle", overrides=["duration=0.5"], observation="state", **FAST
    )
    obs, info = env.reset(seed=0)
    u = np.array([0.9, 0.4])
    rewards = []
    for _ in range(50):
        obs, r, term, trunc, info = env.step(u)
        rewards.append(r)
    assert trunc and not term
    a = env.unwrapped.episode().arrays
    q, r_w = np.array([10.0, 10.0, 10.0]), 0.1  # the scenario's controller.q and r
    e = env.unwrapped.model.error(a.x[1:], a.x_ref[1:])
    du = u - a.u_ref[:-1]
    want = -0.5 * 0.01 * (np.sum(q * e * e, axis=1) + r_w * np.sum(du * du, axis=1))
    np.testing.assert_allclose(rewards, want, rtol=1e-12)
    # The first step is still near the initial error (0.3, -0.3, 0.2): e'Qe ~ 2.2.
    assert rewards[0] == pytest.approx(-0.5 * 0.01 * 10 * (0.09 + 0.09 + 0.04), rel=0.1)
    # A callable replaces it.
    env2 = gymnasium.make(
        UNI,
        scenario="unicycle_circle",
        overrides=["duration=0.1"],
        observation="state",
        reward=lambda s: float(s.t),
        **FAST,
    )
    env2.reset(seed=0)
    assert env2.step(u)[1] == pytest.approx(0.01)


def test_action_bounds_come_from_the_wheel_servos() -> None:
    env = gymnasium.make(
        UNI, scenario="unicycle_circle", overrides=["duration=0.1"], observation="state", **FAST
    )
    plant = env.unwrapped._setup.plant
    w = float(plant._m.actuator_ctrlrange[plant._act[0], 1])  # 60 rad/s in the MJCF
    hi = np.array([plant.wheel_radius * w, 2 * plant.wheel_radius * w / plant.track])
    np.testing.assert_allclose(env.action_space.high, hi)
    np.testing.assert_allclose(env.action_space.low, -hi)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([100.0, 0.0]))
    assert info["clipped"]
    assert env.unwrapped.episode().arrays.u[0, 0] == hi[0]
    moto = gymnasium.make(MOTO, overrides=["duration=0.1"], **FAST)
    assert np.all(np.isinf(moto.action_space.high))  # force-limited servos: no bound


def test_bad_arguments_get_one_line() -> None:
    cases: list[tuple[dict[str, Any], str]] = [
        ({"scenario": "no_such_scenario"}, "no_such_scenario"),
        ({"scenario": "unicycle_circle", "observation": "pixels"}, "not offered"),
        ({"scenario": "unicycle_circle", "observation": "estimate"}, "needs an estimator"),
        ({"scenario": "unicycle_circle"}, "needs sensors"),
        ({"scenario": "motorcycle_lane_change"}, "this environment drives the unicycle"),
        ({"scenario": "unicycle_circle", "on_bounds": "wrap"}, "on_bounds"),
    ]
    for kwargs, needle in cases:
        with pytest.raises(ScenarioError) as err:
            gymnasium.make(UNI, **kwargs, **FAST)
        assert needle in str(err.value) and "\n" not in str(err.value), kwargs
    env = gymnasium.make(
        UNI, scenario="unicycle_circle", observation="state", on_bounds="raise", **FAST
    )
    env.reset(seed=0)
    for action, needle in [([100.0, 0.0], "outside"), ([1.0], "shape"), ([np.nan, 0], "finite")]:
        with pytest.raises(unimoto.gym.ActionError, match=needle) as err:
            env.step(np.array(action))
        assert "\n" not in str(err.value)


@pytest.mark.parametrize("kind", ["sync", "async"])
def test_vector_envs_give_the_returns_of_each_alone(kind: str) -> None:
    kwargs = {"scenario": "unicycle_hinf_hinfkf", "overrides": ["duration=0.3"], **FAST}
    make = [lambda: gymnasium.make(UNI, **kwargs)] * 2
    vec = (gymnasium.vector.SyncVectorEnv if kind == "sync" else gymnasium.vector.AsyncVectorEnv)(
        make
    )
    u = np.array([[0.9, 0.45], [1.1, 0.55]])
    try:
        vec.reset(seed=[3, 4])
        total = np.zeros(2)
        for _ in range(30):
            _, r, term, trunc, _ = vec.step(u)
            total += r
        assert np.all(trunc) and not np.any(term)
    finally:
        vec.close()
    for i, seed in enumerate((3, 4)):
        env = gymnasium.make(UNI, **kwargs)
        env.reset(seed=seed)
        alone = sum(env.step(u[i])[1] for _ in range(30))
        assert total[i] == alone


def test_tuning_example_improves_the_return(monkeypatch: pytest.MonkeyPatch) -> None:
    """examples/tune_kanayama.py as shipped (CI-sized): the cross-entropy search lowers the
    eq. 7.15 cost of the starting gains by at least 40 % (measured when it was written: 46 %
    of the cost remains)."""
    import sys

    monkeypatch.syspath_prepend(str(ROOT / "examples"))
    sys.modules.pop("tune_kanayama", None)
    import tune_kanayama  # type: ignore[import-not-found]

    start, tuned, gains = tune_kanayama.main()
    assert start < tuned < 0.0
    assert tuned / start <= 0.6
    assert set(gains) == {"k_x", "k_y", "k_theta"}


@COMPILE
def test_compiled_environment_gives_the_interpreted_episode() -> None:
    """The two pipeline calls of a step compiled (harness/gym/kernels.py; about 40 s of
    compile on a cold cache) give the interpreted episode to 1e-9: the unicycle circle
    under a deterministic policy, every recorded array and every reward."""
    runs = []
    for backend in ("interpreted", "compiled"):
        env = gymnasium.make(
            UNI,
            scenario="unicycle_circle",
            overrides=["duration=1.0"],
            observation="state",
            backend=backend,
        )
        total, steps, info = episode(env, Feedforward())
        runs.append((total, steps, env.unwrapped.episode().arrays))
    (t_i, n_i, a_i), (t_c, n_c, a_c) = runs
    assert n_i == n_c == 100 and t_c == pytest.approx(t_i, rel=1e-9)
    for name in ("t", "x", "x_ref", "u", "vel"):
        np.testing.assert_allclose(getattr(a_c, name), getattr(a_i, name), rtol=1e-9, atol=0.0)
    # auto, once the two calls are compiled (and so in the disk cache): the compiled episode
    env = gymnasium.make(
        UNI, scenario="unicycle_circle", overrides=["duration=1.0"], observation="state"
    )
    total, steps, _ = episode(env, Feedforward())
    done = env.unwrapped.episode()
    assert done.backend == "compiled" and steps == 100 and total == t_c
    np.testing.assert_array_equal(done.arrays.x, a_c.x)
