"""The compiled twins of the MuJoCo plants' per-step Python give their numbers bit for bit.

numpy's arctan2 and arcsin (models/compiled/npmath.py) against numpy on random arguments;
the state kernel against `MujocoMotorcyclePlant.state` and `planar_velocity`, and the advance kernel
(mj_step called by address) against the Python advance, over a second of random inputs on
two plants side by side: the MjData states must stay equal to the last bit. The same for
the unicycle's advance kernel (rate-limited wheel commands, heading unwrap) and its angle
wrap against `wrap_angle`.
"""

from __future__ import annotations

import numpy as np
import pytest

from unimoto.harness import compiled
from unimoto.harness.plants.compiled import unicycle_step
from unimoto.harness.plants.motorcycle.plant import MujocoMotorcyclePlant
from unimoto.harness.plants.unicycle import MujocoUnicyclePlant, wheel_speeds
from unimoto.models.base import wrap_angle
from unimoto.models.compiled.jit import njit
from unimoto.models.primitives import arcsin, arctan2


@njit
def _atan2_all(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.empty(len(y))
    for i in range(len(y)):
        out[i] = arctan2(y[i], x[i])
    return out


@njit
def _asin_all(s: np.ndarray) -> np.ndarray:
    out = np.empty(len(s))
    for i in range(len(s)):
        out[i] = arcsin(s[i])
    return out


def test_arctan2_and_arcsin_are_numpys() -> None:
    rng = np.random.default_rng(7)
    y, x = rng.uniform(-5, 5, 50_000), rng.uniform(-5, 5, 50_000)
    s = rng.uniform(-1, 1, 50_000)
    np.testing.assert_array_equal(_atan2_all(y, x), np.arctan2(y, x))
    np.testing.assert_array_equal(_asin_all(s), np.arcsin(s))
    edge = np.array([0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan])
    np.testing.assert_array_equal(_atan2_all(edge, edge[::-1].copy()), np.arctan2(edge, edge[::-1]))


def _plant(kernels: bool, monkeypatch: pytest.MonkeyPatch) -> MujocoMotorcyclePlant:
    monkeypatch.setenv(compiled.ENV, "1" if kernels else "0")
    plant = MujocoMotorcyclePlant(timestep=0.001)
    plant.reset(np.array([0.0, 0.0, 0.3, 0.02, 0.0, 5.0, 0.01]), np.array([0.0, 0.0]))
    assert plant._kernels is kernels
    return plant


def test_state_and_advance_kernels_match_the_python_plant(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    compiled.warm()
    fast, ref = _plant(True, monkeypatch), _plant(False, monkeypatch)
    rng = np.random.default_rng(11)
    limited = 0
    for k in range(100):
        np.testing.assert_array_equal(fast.state(), ref.state(), err_msg=f"state at {k}")
        np.testing.assert_array_equal(fast.planar_velocity(), ref.planar_velocity())
        u = rng.normal(0.0, [0.3, 0.2])
        if k % 10 == 9:
            u[0] = 60.0  # a drive torque past its force range
        fast.advance(u, 0.01)
        ref.advance(u, 0.01)
        for name in ("qpos", "qvel", "ctrl", "xpos", "xmat", "act"):
            a, b = getattr(fast.mjdata, name), getattr(ref.mjdata, name)
            np.testing.assert_array_equal(a, b, err_msg=f"{name} at step {k}")
        assert fast._r_roll == ref._r_roll and fast._v_sp == ref._v_sp
        assert fast.failure() == ref.failure()
        np.testing.assert_array_equal(fast.at_limit(), ref.at_limit())  # type: ignore[arg-type]
        limited += int(ref.at_limit().any())  # type: ignore[union-attr]
        np.testing.assert_array_equal(fast.measured_input(), ref.measured_input())
    assert limited >= 5  # the at-limit flags were compared where they are set
    # A roll past the limit and a non-finite state: the same verdicts, the same words.
    for plant in (fast, ref):
        plant.reset(np.array([0.0, 0.0, 0.0, 1.2, 0.0, 5.0, 0.0]), np.array([0.0, 0.0]))
    assert fast.failure() == ref.failure() and ref.failure() is not None
    for plant in (fast, ref):
        plant.mjdata.qvel[3] = np.nan
    assert fast.failure() == ref.failure() and ref.failure().status == "diverged"  # type: ignore[union-attr]


@njit
def _wrap_all(a: np.ndarray) -> np.ndarray:
    out = np.empty(len(a))
    for i in range(len(a)):
        out[i] = unicycle_step.wrap(a[i])
    return out


def test_the_unicycle_wrap_is_wrap_angle() -> None:
    rng = np.random.default_rng(5)
    a = np.concatenate(
        [rng.uniform(-10, 10, 50_000), rng.uniform(-1e4, 1e4, 1000), [np.pi, -np.pi, 0.0, -0.0]]
    )
    np.testing.assert_array_equal(_wrap_all(a), wrap_angle(a))


def test_the_unicycle_advance_kernel_matches_the_python_plant() -> None:
    """A second of random inputs, some that the rate limit spreads over several physics
    steps, some that keep the commands: MjData and the plant's heading stay equal."""
    compiled.warm()
    compiled.load("unicycle")
    fast, ref = MujocoUnicyclePlant(), MujocoUnicyclePlant()
    x0, u0 = np.array([0.5, -0.2, 3.0]), np.array([0.4, 1.2])
    fast.reset(x0, u0)
    ref.reset(x0, u0)
    view = unicycle_step.view_args(fast, 10)
    m_addr, d_addr, qpos, _, _, _, ctrl, force, _, _, ints, floats, cmd, heading, acts, bounds = (
        view[:16]
    )
    rng = np.random.default_rng(3)
    u = u0.copy()
    limited = 0
    for k in range(100):
        if k % 3 == 0:  # else the same input: the commands reach it and stay
            u = u0 + rng.normal(0.0, [0.3, 1.0])
        target = wheel_speeds(u, radius=ref.wheel_radius, track=ref.track)
        heading[0], lim = unicycle_step.advance(
            m_addr, d_addr, qpos, ctrl, force, int(ints[0]), acts, bounds, cmd, target[0],
            target[1], floats[2], 10, int(ints[4]), heading[0],
        )  # fmt: skip
        ref.advance(u, 0.01)
        for name in ("qpos", "qvel", "ctrl", "act"):
            a, b = getattr(fast.mj_data, name), getattr(ref.mj_data, name)
            np.testing.assert_array_equal(a, b, err_msg=f"{name} at step {k}")
        np.testing.assert_array_equal(cmd, ref._cmd)
        assert heading[0] == ref._theta, k
        assert lim == ref._limited, k
        limited += int(lim)
    assert 5 <= limited < 100  # the flag was compared both ways
    assert ref._theta > np.pi + 0.2  # unwrapped across the quaternion's wrap at pi
