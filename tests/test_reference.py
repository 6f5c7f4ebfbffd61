"""Unicycle reference paths: feedforward consistency with eq. 7.1, heading, flat output,
waypoint spline, and the spline machinery underneath."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unimoto.harness.references.spline import quintic_hermite, smoothstep, waypoint_curve
from unimoto.harness.references.unicycle import UNICYCLE_PATHS, unicycle_reference

WAYPOINTS = [[0.0, 0.0], [3.0, 1.0], [6.0, -1.0], [9.0, 2.0], [7.0, 5.0]]


def _ref(path: str, speed: float = 1.0):
    return unicycle_reference(
        path, speed=speed, waypoints=WAYPOINTS if path == "waypoints" else None
    )


def _horizon(ref) -> float:
    return (ref.duration or 12.0) + 2.0


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


@pytest.mark.parametrize("path", UNICYCLE_PATHS)
def test_feedforward_reproduces_the_reference(path: str) -> None:
    """RK4 at 1 ms on eq. 7.1 with u_ref(t) from x_ref(0) stays on x_ref (docs/mathematics.md)."""
    ref = _ref(path)
    h, T = 1e-3, _horizon(ref)
    n = int(round(T / h))
    U = ref.inputs(np.arange(2 * n + 1) * (0.5 * h))  # inputs at the RK4 half steps
    v, w = U[:, 0].tolist(), U[:, 1].tolist()
    x, y, th = (float(c) for c in ref.state(0.0))
    worst = 0.0
    X_ref = ref.states(np.arange(n + 1) * h)
    for k in range(n):
        i = 2 * k

        def f(th_: float, j: int) -> tuple[float, float, float]:
            return v[j] * math.cos(th_), v[j] * math.sin(th_), w[j]

        k1 = f(th, i)
        k2 = f(th + 0.5 * h * k1[2], i + 1)
        k3 = f(th + 0.5 * h * k2[2], i + 1)
        k4 = f(th + h * k3[2], i + 2)
        x += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
        y += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
        th += h / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        if k % 100 == 99:
            worst = max(worst, float(np.max(np.abs(np.array([x, y, th]) - X_ref[k + 1]))))
    assert worst < 1e-6


@pytest.mark.parametrize("path", UNICYCLE_PATHS)
def test_heading_is_the_flat_velocity_angle_and_continuous(path: str) -> None:
    ref = _ref(path)
    t = np.arange(0.0, _horizon(ref), 1e-3)
    X, U, F = ref.states(t), ref.inputs(t), ref.flats(t)
    vel = F[1]
    moving = np.abs(U[:, 0]) > 1e-6
    sign = np.sign(U[:, 0])[:, None]  # reversing: theta = atan2(-y_dot, -x_dot)
    ang = np.arctan2(sign[:, 0] * vel[:, 1], sign[:, 0] * vel[:, 0])
    assert np.max(np.abs(_wrap(X[moving, 2] - ang[moving]))) < 1e-9
    # |v| equals the flat speed, and the heading never jumps (through the parking stops too).
    assert np.max(np.abs(np.abs(U[:, 0]) - np.linalg.norm(vel, axis=1))) < 1e-12
    assert np.max(np.abs(np.diff(X[:, 2]))) < 1e-2


@pytest.mark.parametrize("path", UNICYCLE_PATHS)
def test_flat_derivatives_match_finite_differences(path: str) -> None:
    ref = _ref(path)
    rng = np.random.default_rng(7)
    t = rng.uniform(0.0, _horizon(ref), 200)
    h = 1e-5
    F, Fp, Fm = ref.flats(t), ref.flats(t + h), ref.flats(t - h)
    assert np.max(np.abs((Fp[0] - Fm[0]) / (2 * h) - F[1])) < 1e-7
    assert np.max(np.abs((Fp[1] - Fm[1]) / (2 * h) - F[2])) < 1e-6


@pytest.mark.parametrize("path", UNICYCLE_PATHS)
def test_scalar_calls_match_the_vectorized_ones(path: str) -> None:
    ref = _ref(path)
    ts = [0.0, 3.3, 1.1, 3.3, 7.9]  # revisits a time: the one-entry cache must not go stale
    X, U, F = ref.states(np.array(ts)), ref.inputs(np.array(ts)), ref.flats(np.array(ts))
    for k, t in enumerate(ts):
        np.testing.assert_allclose(ref.state(t), X[k], rtol=0, atol=1e-13)
        np.testing.assert_allclose(ref.input(t), U[k], rtol=0, atol=1e-13)
        for j, a in enumerate(ref.flat(t)):
            np.testing.assert_allclose(a, F[j, k], rtol=0, atol=1e-13)


@pytest.mark.parametrize("path", ["circle", "eight", "curve", "waypoints"])
def test_curves_run_at_the_requested_speed(path: str) -> None:
    ref = _ref(path, speed=1.7)
    t = np.linspace(0.0, _horizon(ref), 5001)
    assert np.max(np.abs(ref.inputs(t)[:, 0] / 1.7 - 1.0)) < 1e-7
    if path != "waypoints":
        np.testing.assert_allclose(ref.state(0.0), [0.0, 0.0, 0.0], atol=1e-12)
    assert ref.duration is None or path == "waypoints"


def test_circle_is_exact() -> None:
    ref = unicycle_reference("circle", speed=1.0, size=2.0)
    t = np.linspace(0.0, 30.0, 301)
    X, U = ref.states(t), ref.inputs(t)
    np.testing.assert_allclose(np.hypot(X[:, 0], X[:, 1] - 2.0), 2.0, atol=1e-12)
    np.testing.assert_allclose(X[:, 2], t / 2.0, atol=1e-9)  # unwrapped heading
    np.testing.assert_allclose(
        U, np.column_stack([np.ones_like(t), 0.5 * np.ones_like(t)]), atol=1e-9
    )


def test_parking_manoeuvre() -> None:
    ref = unicycle_reference("parking", speed=1.0, size=1.0)
    assert ref.duration == pytest.approx(14.1218, abs=1e-4)
    np.testing.assert_allclose(ref.state(0.0), [0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(ref.input(0.0), [1.0, 0.0], atol=1e-15)
    stop = ref.t_forward
    np.testing.assert_allclose(ref.state(stop), [3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(ref.input(stop), [0.0, 0.0], atol=1e-12)
    t_back = np.linspace(stop + 0.01, ref.duration - 0.01, 500)
    U = ref.inputs(t_back)
    assert np.all(U[:, 0] < 0.0) and np.min(U[:, 0]) == pytest.approx(-1.0, abs=1e-4)
    X = ref.states(t_back)
    assert np.max(np.abs(X[:, 2])) == pytest.approx(math.atan(2.1875 / 3.0), abs=1e-4)
    for t in (ref.duration, ref.duration + 5.0):  # parked, and held still
        np.testing.assert_allclose(ref.state(t), [0.0, -1.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(ref.input(t), [0.0, 0.0], atol=1e-12)


def test_waypoints_pass_through_the_points_and_are_c2() -> None:
    ref = _ref("waypoints", speed=1.3)
    tm = ref.motion.timing
    nodes_s = tm.tau_of_s.breaks
    nodes_tau = tm.tau_of_s.evaluate(nodes_s, 0)[0]
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(WAYPOINTS, axis=0), axis=1))])
    for k, tau_k in enumerate(chord):
        j = int(np.argmin(np.abs(nodes_tau - tau_k)))
        assert nodes_tau[j] == pytest.approx(tau_k, abs=1e-12)  # the knots are table nodes
        t_k = nodes_s[j] / 1.3
        np.testing.assert_allclose(ref.state(t_k)[:2], WAYPOINTS[k], rtol=0, atol=1e-9)
        if 0 < k < len(chord) - 1:
            e = 1e-8
            a_minus, a_plus = ref.flats(np.array([t_k - e, t_k + e]))[2]
            assert np.max(np.abs(a_plus - a_minus)) < 1e-6
    assert ref.duration == pytest.approx(tm.length / 1.3, rel=1e-12)
    # Starts at the first point along the spline's tangent; goes on straight after the end.
    d = waypoint_curve(WAYPOINTS).derivs(np.array([0.0]))[1, 0]
    assert ref.state(0.0)[2] == pytest.approx(math.atan2(d[1], d[0]), abs=1e-12)
    U = ref.inputs(np.linspace(ref.duration, ref.duration + 3.0, 50))
    np.testing.assert_allclose(U, np.column_stack([np.full(50, 1.3), np.zeros(50)]), atol=1e-7)


@pytest.mark.parametrize(
    ("points", "match"),
    [
        ([[1.0, 2.0]], "at least 2 points, got 1"),
        ([[0.0, 0.0], [1.0, 1.0], [1.0, 1.0], [2.0, 0.0]], r"waypoints\[2\] \[1.0, 1.0\] repeats"),
        ([[0.0, 0.0, 1.0], [1.0, 1.0, 1.0]], "pairs"),
        ([[0.0, 0.0], [1.0, float("nan")]], "finite"),
        ([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]], "stop"),
    ],
)
def test_bad_waypoints_raise(points, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        unicycle_reference("waypoints", speed=1.0, waypoints=points)


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="circle, eight, curve, parking, waypoints"):
        unicycle_reference("spiral", speed=1.0)
    with pytest.raises(ValueError, match="speed"):
        unicycle_reference("circle", speed=0.0)
    with pytest.raises(ValueError, match="size"):
        unicycle_reference("circle", speed=1.0, size=-1.0)
    with pytest.raises(ValueError, match="needs waypoints"):
        unicycle_reference("waypoints", speed=1.0)


def test_quintic_hermite_reproduces_a_quintic() -> None:
    rng = np.random.default_rng(3)
    c = rng.normal(size=6)
    P = np.polynomial.Polynomial(c)
    x = np.sort(rng.uniform(-2.0, 3.0, 9))
    hp = quintic_hermite(x, P(x), P.deriv(1)(x), P.deriv(2)(x))
    xs = rng.uniform(x[0], x[-1], 100)
    vals = hp.evaluate(xs, 4)
    for nu in range(5):
        np.testing.assert_allclose(vals[nu], P.deriv(nu)(xs), rtol=1e-9, atol=1e-9)


def test_smoothstep_is_c3() -> None:
    u = np.array([0.0, 1.0])
    for nu in (1, 2, 3):
        np.testing.assert_allclose(smoothstep(u, nu), 0.0, atol=1e-12)
    assert smoothstep(0.5) == pytest.approx(0.5) and smoothstep(0.5, 1) == pytest.approx(2.1875)
    h, u = 1e-6, np.array([0.2, 0.6])
    np.testing.assert_allclose(
        (smoothstep(u + h, 2) - smoothstep(u - h, 2)) / (2 * h), smoothstep(u, 3), rtol=1e-7
    )
