"""Motorcycle reference paths: the reference is a trajectory of the corrected model
(docs/mathematics.md), the lean balances the roll equation (3.7), delta = atan(p sigma)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import unimoto.models.motorcycle as mm
from unimoto.harness.references.motorcycle import (
    MOTORCYCLE_PATHS,
    balance_lean,
    motorcycle_reference,
)
from unimoto.models.motorcycle import MotorcycleParams

P = MotorcycleParams()
SPEED = 5.0
WAYPOINTS = [[0.0, 0.0], [20.0, 0.0], [40.0, 5.0], [60.0, 0.0], [80.0, -5.0]]


def f_inline(x: np.ndarray, u: np.ndarray, p: MotorcycleParams = P) -> np.ndarray:
    """The corrected 7-state model of docs/mathematics.md, written out independently."""
    _, _, psi, phi, phid, v, delta = x
    vd, dd = u
    sigma = math.tan(delta) / p.p
    psi_dd = vd * sigma + v * dd / (p.p * math.cos(delta) ** 2)
    phi_dd = (
        p.g * math.sin(phi)
        + math.cos(phi) * ((1.0 + p.h * sigma * math.sin(phi)) * sigma * v**2 + p.b * psi_dd)
    ) / p.h
    return np.array(
        [v * math.cos(psi), v * math.sin(psi), v * sigma, phid, phi_dd, vd, dd], dtype=float
    )


_CACHE: dict[tuple[str, str], object] = {}


def _ref(path: str, lean: str = "exact"):
    key = (path, lean)
    if key not in _CACHE:
        wps = WAYPOINTS if path == "waypoints" else None
        _CACHE[key] = motorcycle_reference(
            path,
            speed=SPEED,
            params=P,
            waypoints=wps,
            lean=lean,  # type: ignore[arg-type]
        )
    return _CACHE[key]


def _times(ref, n: int = 300, seed: int = 0) -> np.ndarray:
    end = (ref.duration or 12.0) + 3.0
    return np.sort(np.random.default_rng(seed).uniform(-1.0, end, n))


def _fd_residual(ref, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|d/dt x_ref - f(x_ref, u_ref)| per row (central difference, 1e-5 s), and row scales."""
    h = 1e-5
    X, U = ref.states(t), ref.inputs(t)
    dX = (ref.states(t + h) - ref.states(t - h)) / (2 * h)
    F = np.array([f_inline(x, u) for x, u in zip(X, U, strict=True)])
    return np.max(np.abs(dX - F), axis=0), np.max(np.abs(F), axis=0)


@pytest.mark.parametrize("path", MOTORCYCLE_PATHS)
def test_reference_is_a_trajectory_of_the_model(path: str) -> None:
    """f(x_ref, u_ref) = d/dt x_ref in every row, the roll row (phi_ddot) included."""
    err, scale = _fd_residual(_ref(path), _times(_ref(path)))
    assert np.all(err <= 1e-4 * np.maximum(scale, 1e-2)), (err, scale)
    assert err[4] < 1e-9  # the roll equation residual [rad/s^2]


def test_inline_model_matches_models_motorcycle() -> None:
    rng = np.random.default_rng(11)
    for _ in range(20):
        x = rng.normal(size=7) * [5, 5, 1, 0.3, 0.5, 1, 0.3] + [0, 0, 0, 0, 0, 5, 0]
        u = rng.normal(size=2)
        np.testing.assert_allclose(mm.f(x, u, P.vector()), f_inline(x, u), rtol=1e-12, atol=1e-12)


def test_quasi_static_lean_is_not_a_trajectory_but_balances_statically() -> None:
    """lean='quasi_static' solves (R) with phi_ddot = 0 at each t; its roll row is off by
    phi_ddot_d, two orders of magnitude above the exact lean's on the slalom."""
    qs, ex = _ref("slalom", "quasi_static"), _ref("slalom")
    t = _times(ex, 200)
    X = qs.states(t)
    F = np.array([f_inline(x, u) for x, u in zip(X, qs.inputs(t), strict=True)])
    assert np.max(np.abs(F[:, 4])) < 1e-9  # statically balanced: the model's phi_ddot is 0
    err_qs, _ = _fd_residual(qs, t)
    err_ex, _ = _fd_residual(ex, t)
    assert err_qs[4] > 0.03 and err_qs[4] > 1e4 * err_ex[4]
    # ... while the exact lean differs from the quasi-static one by about 0.01 rad.
    assert 0.005 < np.max(np.abs(X[:, 3] - ex.states(t)[:, 3])) < 0.03


def test_circle_lean_is_constant_and_exact() -> None:
    ref = _ref("circle")
    t = _times(ref)
    X, U = ref.states(t), ref.inputs(t)
    sigma, v = 1.0 / 20.0, SPEED
    phi = X[:, 3]
    np.testing.assert_allclose(phi, phi[0], rtol=0, atol=1e-14)
    np.testing.assert_allclose(X[:, 4], 0.0, atol=1e-14)
    np.testing.assert_allclose(U, 0.0, atol=1e-9)
    residual = (
        P.g * math.sin(phi[0])
        + math.cos(phi[0]) * (1.0 + P.h * sigma * math.sin(phi[0])) * sigma * v**2
    )
    assert abs(residual) < 1e-12
    assert phi[0] == pytest.approx(-0.1263037, abs=1e-7)  # leans into the left turn
    small_angle = -sigma * v**2 / P.g  # -0.12742: 1.1e-3 rad off at v = 5 m/s, R = 20 m
    assert 1.0e-3 < abs(phi[0] - small_angle) < 1.3e-3
    assert phi[0] == pytest.approx(mm.lean_for_turn(sigma, v, P), abs=1e-12)
    np.testing.assert_allclose(X[:, 6], math.atan(P.p * sigma), atol=1e-12)
    np.testing.assert_allclose(np.hypot(X[:, 0], X[:, 1] - 20.0), 20.0, atol=1e-9)


def test_balance_lean_solves_the_static_roll_equation() -> None:
    rng = np.random.default_rng(5)
    sigma, v, psi_dd = rng.uniform(-0.2, 0.2, 50), rng.uniform(1, 15, 50), rng.normal(size=50)
    phi = balance_lean(sigma, v, psi_dd, P)
    s, c = np.sin(phi), np.cos(phi)
    res = P.g * s + c * ((1.0 + P.h * sigma * s) * sigma * v**2 + P.b * psi_dd)
    assert np.max(np.abs(res)) < 1e-10 and np.all(np.abs(phi) < 0.5 * math.pi)


@pytest.mark.parametrize("path", MOTORCYCLE_PATHS)
def test_steer_is_atan_of_wheelbase_times_curvature(path: str) -> None:
    ref = _ref(path)
    t = _times(ref)
    X, F = ref.states(t), ref.flats(t)
    (xd, yd), (xdd, ydd) = F[1].T, F[2].T
    sigma = (xd * ydd - yd * xdd) / np.hypot(xd, yd) ** 3
    np.testing.assert_allclose(X[:, 6], np.arctan(P.p * sigma), rtol=0, atol=1e-12)
    np.testing.assert_allclose(X[:, 5], SPEED, rtol=1e-8)
    np.testing.assert_allclose(np.cos(X[:, 2]) * X[:, 5], xd, atol=1e-8)  # psi: path tangent
    np.testing.assert_allclose(np.sin(X[:, 2]) * X[:, 5], yd, atol=1e-8)


@pytest.mark.parametrize("path", MOTORCYCLE_PATHS)
def test_start_at_the_origin_heading_plus_x(path: str) -> None:
    ref = _ref(path)
    x0 = ref.state(0.0)
    if path == "waypoints":
        d = ref.motion.curve.derivs(np.array([0.0]))[1, 0]
        np.testing.assert_allclose(x0[:2], [0.0, 0.0], atol=1e-12)
        assert x0[2] == pytest.approx(math.atan2(d[1], d[0]), abs=1e-12)
    else:
        np.testing.assert_allclose(x0[:3], 0.0, atol=1e-12)
    assert x0[5] == pytest.approx(SPEED, rel=1e-9)


@pytest.mark.parametrize("path", ["lane_change", "overtake", "waypoints"])
def test_open_paths_end_straight_and_upright(path: str) -> None:
    ref = _ref(path)
    end = ref.motion.timing.length / SPEED  # end of the curved part, where the BVP ends
    for e in (1e-7,):
        a, b = ref.states(np.array([end - e, end + e]))
        np.testing.assert_allclose(a[3:5], b[3:5], atol=1e-6)  # tail joins the BVP smoothly
    late = ref.states(np.array([end + 5.0, end + 20.0]))
    assert np.max(np.abs(late[:, 3:5])) < 1e-8  # the lean decays as exp(-sqrt(g/h) t)
    np.testing.assert_allclose(ref.inputs(np.array([end + 5.0])), 0.0, atol=1e-9)
    if path != "waypoints":
        lateral = {"lane_change": 3.5, "overtake": 0.0}[path]
        assert ref.state(end + 10.0)[1] == pytest.approx(lateral, abs=1e-9)
        assert ref.duration == pytest.approx({"lane_change": 16.0, "overtake": 32.0}[path])


def test_slalom_is_periodic() -> None:
    ref = _ref("slalom")
    period = ref.motion.timing.length / SPEED
    t = np.linspace(0.0, period, 50)
    A, B = ref.states(t), ref.states(t + 2 * period)
    np.testing.assert_allclose(B[:, 3:], A[:, 3:], atol=1e-9)
    np.testing.assert_allclose(B[:, 0] - A[:, 0], 60.0, atol=1e-8)
    np.testing.assert_allclose(B[:, 1:3], A[:, 1:3], atol=1e-8)
    assert ref.duration is None
    assert np.max(np.abs(ref.states(np.linspace(0, period, 400))[:, 1])) == pytest.approx(
        3.0, abs=1e-3
    )


def test_scalar_calls_match_the_vectorized_ones() -> None:
    ref = _ref("overtake")
    ts = [0.0, 9.5, 2.0, 9.5]
    X, U = ref.states(np.array(ts)), ref.inputs(np.array(ts))
    for k, t in enumerate(ts):
        np.testing.assert_allclose(ref.state(t), X[k], rtol=0, atol=1e-13)
        np.testing.assert_allclose(ref.input(t), U[k], rtol=0, atol=1e-13)


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="lane_change, circle, slalom, overtake, waypoints"):
        motorcycle_reference("eight", speed=5.0, params=P)
    with pytest.raises(ValueError, match="speed"):
        motorcycle_reference("circle", speed=-1.0, params=P)
    with pytest.raises(ValueError, match="repeats"):
        motorcycle_reference("waypoints", speed=5.0, params=P, waypoints=[[0, 0], [0, 0]])


# ----------------------------------------------------------------------------- opt-in terms

TERMS = MotorcycleParams(kappa=0.04, lean_steer=True)


@pytest.mark.parametrize("path", ["circle", "slalom", "lane_change"])
@pytest.mark.parametrize(
    "params",
    [TERMS, MotorcycleParams(kappa=0.04), MotorcycleParams(lean_steer=True)],
    ids=["both", "kappa", "lean_steer"],
)
def test_reference_with_model_terms_is_a_trajectory_of_that_model(
    path: str, params: MotorcycleParams
) -> None:
    """With kappa and lean-steer kinematics the reference is a trajectory of the model with
    those params (f = models.motorcycle.f, tested against the written-out rows there), and
    delta_d = atan(p sigma_d cos(phi_d))."""
    ref = motorcycle_reference(path, speed=SPEED, params=params)
    t = _times(ref, 200)
    h = 1e-5
    X, U = ref.states(t), ref.inputs(t)
    dX = (ref.states(t + h) - ref.states(t - h)) / (2 * h)
    F = np.array([mm.f(x, u, params.vector()) for x, u in zip(X, U, strict=True)])
    err, scale = np.max(np.abs(dX - F), axis=0), np.max(np.abs(F), axis=0)
    assert np.all(err <= 1e-4 * np.maximum(scale, 1e-2)), (err, scale)
    assert err[4] < 1e-9  # the roll equation residual [rad/s^2]
    Fl = ref.flats(t)
    (xd, yd), (xdd, ydd) = Fl[1].T, Fl[2].T
    sigma = (xd * ydd - yd * xdd) / np.hypot(xd, yd) ** 3
    c4 = np.cos(X[:, 3]) if params.lean_steer else 1.0
    np.testing.assert_allclose(X[:, 6], np.arctan(P.p * sigma * c4), rtol=0, atol=1e-12)
    # The model with the defaults is not satisfied by this reference (the terms matter).
    F0 = np.array([f_inline(x, u) for x, u in zip(X, U, strict=True)])
    assert np.max(np.abs(F0[:, 4] - dX[:, 4])) > 1e-4


def test_circle_lean_with_gyroscopic_term() -> None:
    ref = motorcycle_reference("circle", speed=SPEED, params=TERMS)
    phi = ref.state(0.0)[3]
    assert phi == pytest.approx(mm.lean_for_turn(1.0 / 20.0, SPEED, TERMS), abs=1e-12)
    assert phi < _ref("circle").state(0.0)[3] < 0.0  # (1 + kappa) leans a little further
    assert ref.state(0.0)[6] == pytest.approx(math.atan(P.p * math.cos(phi) / 20.0), abs=1e-14)


def test_defaults_reference_arithmetic_unchanged() -> None:
    """Explicit default params give the bit-identical reference (kappa = 0.0 adds exactly)."""
    a = _ref("slalom")
    b = motorcycle_reference(
        "slalom", speed=SPEED, params=MotorcycleParams(kappa=0.0, lean_steer=False)
    )
    t = _times(a, 50)
    np.testing.assert_array_equal(a.states(t), b.states(t))
    np.testing.assert_array_equal(a.inputs(t), b.inputs(t))
    rng = np.random.default_rng(5)
    sigma, v, psi_dd = rng.uniform(-0.2, 0.2, 50), rng.uniform(1, 15, 50), rng.normal(size=50)
    c, k = sigma * v**2 + P.b * psi_dd, P.h * sigma**2 * v**2
    phi = np.arctan(-c / P.g)
    for _ in range(60):  # the seed's Newton iteration, verbatim
        cp = np.cos(phi)
        step = (P.g * np.tan(phi) + c + k * np.sin(phi)) / (P.g / cp**2 + k * cp)
        phi = np.clip(phi - step, -0.5 * math.pi + 1e-9, 0.5 * math.pi - 1e-9)
        if np.all(np.abs(step) < 1e-15):
            break
    np.testing.assert_array_equal(balance_lean(sigma, v, psi_dd, P), phi)
