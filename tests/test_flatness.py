"""Flatness-based control of the unicycle (eqs. 7.44-7.55, 7.65) on the paper-model plant."""

from __future__ import annotations

import numpy as np
import pytest

from unimoto.controllers.flatness import (
    FlatnessController,
    compensator,
    flat_accelerations,
    gains_from_poles,
)
from unimoto.estimators.dkf import DerivativeFreeKF
from unimoto.harness.plants.model import ModelPlant
from unimoto.models.base import FloatArray
from unimoto.models.belief import Belief
from unimoto.models.unicycle import unicycle_model

UNI = unicycle_model()
DT = 0.01  # control period [s]


class Circle:
    """Position R (sin wt, 1 - cos wt): speed R w, heading w t."""

    state_names = ("x", "y", "theta")

    def __init__(self, radius: float = 2.0, rate: float = 0.5) -> None:
        self.r, self.w = radius, rate

    def flat(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        r, w = self.r, self.w
        c, s = np.cos(w * t), np.sin(w * t)
        return r * np.array([s, 1 - c]), r * w * np.array([c, s]), r * w * w * np.array([-s, c])

    def state(self, t: float) -> FloatArray:
        return np.array([*self.flat(t)[0], self.w * t])

    def input(self, t: float) -> FloatArray:
        return np.array([self.r * self.w, self.w])


class SlowingLine:
    """Along x with speed 0.5 + 0.48 cos(pi t / 5): down to 0.02 m/s at t = 5 s."""

    state_names = ("x", "y", "theta")

    def flat(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        a = np.pi / 5
        pos = 0.5 * t + 0.48 / a * np.sin(a * t)
        return (
            np.array([pos, 0.0]),
            np.array([self.speed(t), 0.0]),
            np.array([-0.48 * a * np.sin(a * t), 0.0]),
        )

    def speed(self, t: float) -> float:
        return 0.5 + 0.48 * np.cos(np.pi * t / 5)

    def state(self, t: float) -> FloatArray:
        return np.array([self.flat(t)[0][0], 0.0, 0.0])

    def input(self, t: float) -> FloatArray:
        return np.array([self.speed(t), 0.0])


def closed_loop(ctl: FlatnessController, ref, *, x_err, duration, estimator=None, seed=0):
    """Run the loop; return times (N,), position error norms (N,), singular flags (N,)."""
    rng = np.random.default_rng(seed)
    plant = ModelPlant(UNI, timestep=0.001)
    x0 = ref.state(0.0) + np.asarray(x_err)
    plant.reset(x0, ref.input(0.0))
    ctl.reset(ref.input(0.0))
    if estimator is not None:
        estimator.reset(x0, np.eye(3) * 1e-4)
    n = round(duration / DT)
    err, flags = np.zeros(n), np.zeros(n, dtype=bool)
    for k in range(n):
        t = k * DT
        x = plant.state()
        err[k] = np.linalg.norm(x[:2] - ref.flat(t)[0])
        if estimator is None:
            belief = Belief.exact(x)
        else:
            belief = estimator.update(x[:2] + 0.02 * rng.standard_normal(2), np.array([0, 1]))
        u = ctl(t, belief, ref)
        flags[k] = ctl.info.singular
        plant.advance(u, DT)
        if estimator is not None:
            estimator.predict(u, DT)
    return np.arange(n) * DT, err, flags


@pytest.mark.parametrize("poles", [(-1.0, -2.0), (-1.5, -4.0)])
def test_tracking_error_decays_at_the_slow_pole(poles: tuple[float, float]) -> None:
    ctl = FlatnessController(dt=DT, poles=poles)
    t, err, flags = closed_loop(ctl, Circle(), x_err=[0.3, -0.3, 0.2], duration=20.0)
    assert err[-1] < 1e-4  # measured 1.6e-9 (poles -1, -2), 1.2e-13 (-1.5, -4)
    slow = max(poles)
    i1, i2 = round(6.0 / DT), round(12.0 / DT)
    rate = np.log(err[i2] / err[i1]) / (t[i2] - t[i1])
    assert rate == pytest.approx(slow, rel=0.1)  # measured -0.996 and -1.494
    assert ctl.singular_events() == 0 and not flags.any()


def test_singularity_counted_when_the_reference_nearly_stops() -> None:
    ref = SlowingLine()
    ctl = FlatnessController(dt=DT, poles=(-2.0, -3.0), xi_min=0.1)
    t, err, flags = closed_loop(ctl, ref, x_err=[0.0, 0.0, 0.0], duration=8.0)
    events = ctl.singular_events()
    assert events == int(flags.sum()) > 20  # the guard fired
    hit = t[flags]
    # measured: 221 steps, from 4.06 s (reference at 0.101 m/s) to 6.26 s: the clamped vehicle
    # runs ahead of the slow reference and waits (xi held at xi_min) until it catches up
    assert ref.speed(hit[0]) == pytest.approx(ctl.xi_min, abs=0.01)
    assert hit[0] < 5.0 < hit[-1] < 7.0
    assert len(hit) == round((hit[-1] - hit[0]) / DT) + 1  # one contiguous episode
    assert np.all(np.isfinite(err)) and err.max() < 0.15  # measured 0.099 m
    assert err[-1] < 0.02  # measured 0.0057 m
    # a fresh reset clears the count
    ctl.reset(ref.input(0.0))
    assert ctl.singular_events() == 0


@pytest.mark.parametrize("seed", range(3))
def test_inverse_map_round_trips(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(100):
        th = rng.uniform(-np.pi, np.pi)
        xi = rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 5.0)
        alpha, omega = rng.normal(size=2)
        u1, u2 = flat_accelerations(th, xi, alpha, omega)
        a2, w2 = compensator(th, xi, u1, u2)
        assert abs(a2 - alpha) < 1e-12 and abs(w2 - omega) < 1e-12
        u = rng.normal(size=2)
        back = flat_accelerations(th, xi, *compensator(th, xi, *u))
        assert np.max(np.abs(back - u)) < 1e-12


def test_flat_accelerations_are_the_second_derivative_of_the_motion() -> None:
    """eq. 7.48 checked by finite differences of eta_dot = xi (cos th, sin th)."""
    th, xi, alpha, omega, h = 0.7, 1.3, 0.4, -0.8, 1e-5

    def eta_dot(s: float) -> FloatArray:
        return (xi + alpha * s) * np.array([np.cos(th + omega * s), np.sin(th + omega * s)])

    fd = (eta_dot(h) - eta_dot(-h)) / (2 * h)
    assert np.max(np.abs(fd - flat_accelerations(th, xi, alpha, omega))) < 1e-8


def test_gains_from_poles() -> None:
    assert gains_from_poles(-2.0, -3.0) == (6.0, 5.0)
    with pytest.raises(ValueError, match="negative"):
        gains_from_poles(-1.0, 0.5)


def test_velocity_from_the_belief_is_used() -> None:
    """With belief.velocity = xi (cos, sin) the output is unchanged; an offset dv moves the
    flat input by -kd dv, which the compensator maps to omega exactly."""
    ref = Circle()
    x = np.array([0.1, -0.05, 0.2])
    a = FlatnessController(dt=DT, poles=(-1.0, -2.0))
    a.reset(ref.input(0.0))
    u_none = a(0.0, Belief.exact(x), ref)
    xi = ref.input(0.0)[0]
    vel = xi * np.array([np.cos(x[2]), np.sin(x[2])])
    for dv, expect_same in [(np.zeros(2), True), (np.array([0.0, 0.1]), False)]:
        b = FlatnessController(dt=DT, poles=(-1.0, -2.0))
        b.reset(ref.input(0.0))
        u = b(0.0, Belief.exact(x, velocity=vel + dv), ref)
        if expect_same:
            assert np.array_equal(u, u_none)
        else:
            du = -b.kd * dv
            d_omega = (du[1] * np.cos(x[2]) - du[0] * np.sin(x[2])) / xi
            assert u[1] - u_none[1] == pytest.approx(d_omega, abs=1e-12)


def test_with_the_derivative_free_filter_in_the_loop() -> None:
    """Seed Sect. 7.3.3.2: GPS (0.02 m) -> DKF -> flatness control on the circle."""
    dkf = DerivativeFreeKF(model=UNI, meas_std=[0.02, 0.02, 0.1], process_var=0.01)
    ctl = FlatnessController(dt=DT, poles=(-1.0, -2.0))
    t, err, _ = closed_loop(ctl, Circle(), x_err=[0.2, -0.2, 0.1], duration=20.0, estimator=dkf)
    late = t > 10.0
    assert np.sqrt(np.mean(err[late] ** 2)) < 0.015  # measured 0.0044 m (seeds 0-2: 0.0035-0.0044)
    assert err[0] > 0.25
