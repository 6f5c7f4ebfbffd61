"""The corrected 7-state motorcycle model: Jacobians, rows of eq. 7.71, lean, instability."""

from __future__ import annotations

import numpy as np
import pytest

from unimoto.models.motorcycle import (
    MotorcycleParams,
    drift,
    f,
    input_gain,
    jacobians,
    lean_for_turn,
    lean_residual,
    motorcycle_model,
)

P = MotorcycleParams(p=1.4, b=0.6, h=0.55, g=9.81)


def _random_points(n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    pts = []
    for _ in range(n):
        x = np.array(
            [
                rng.uniform(-10, 10),
                rng.uniform(-10, 10),
                rng.uniform(-np.pi, np.pi),
                rng.uniform(-0.8, 0.8),  # roll [rad]
                rng.uniform(-2, 2),
                rng.uniform(0.5, 15),  # speed [m/s]
                rng.uniform(-0.6, 0.6),  # steering [rad]
            ]
        )
        u = rng.uniform(-2, 2, size=2)
        pts.append((x, u))
    return pts


def _fd(fun, z: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(len(z)):
        dz = np.zeros_like(z)
        dz[i] = eps * max(1.0, abs(z[i]))
        cols.append((fun(z + dz) - fun(z - dz)) / (2 * dz[i]))
    return np.stack(cols, axis=1)


@pytest.mark.parametrize("params", [P, MotorcycleParams(p=1.2, b=0.45, h=0.7, g=9.81)])
def test_jacobians_match_central_differences(params: MotorcycleParams) -> None:
    for x, u in _random_points(25, seed=7):
        A, B = jacobians(x, u, params.vector())
        A_fd = _fd(lambda z, u=u: f(z, u, params.vector()), x)
        B_fd = _fd(lambda w, x=x: f(x, w, params.vector()), u)
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-7)


def test_rows_match_the_hand_expanded_seed() -> None:
    """Rows 1-4, 6, 7 of eq. 7.71 as printed; row 5 as corrected in docs/mathematics.md."""
    for x, u in _random_points(20, seed=11):
        xd = f(x, u, P.vector())
        x3, x4, x5, x6, x7 = x[2], x[3], x[4], x[5], x[6]
        assert xd[0] == pytest.approx(x6 * np.cos(x3), abs=1e-14)
        assert xd[1] == pytest.approx(x6 * np.sin(x3), abs=1e-14)
        assert xd[2] == pytest.approx(x6 * np.tan(x7) / P.p, abs=1e-14)
        assert xd[3] == x5
        assert xd[5] == u[0]
        assert xd[6] == u[1]
        sigma = np.tan(x7) / P.p
        psi_ddot = u[0] * sigma + u[1] * x6 / (P.p * np.cos(x7) ** 2)  # eq. 7.70
        phi_ddot = (
            P.g * np.sin(x4)
            + np.cos(x4) * ((1 + P.h * sigma * np.sin(x4)) * sigma * x6**2 + P.b * psi_ddot)
        ) / P.h
        assert xd[4] == pytest.approx(phi_ddot, rel=1e-13, abs=1e-13)


def test_input_gain_is_affine_part() -> None:
    rng = np.random.default_rng(3)
    for x, u in _random_points(5, seed=5):
        w = rng.normal(size=2)
        # f is affine in u: f(x, u + w) - f(x, u) = G(x) w.
        np.testing.assert_allclose(
            f(x, u + w, P.vector()) - f(x, u, P.vector()), input_gain(x, P.vector()) @ w, atol=1e-12
        )


@pytest.mark.parametrize("sigma", [0.01, 0.05, 0.2, 0.7, 2.5])
@pytest.mark.parametrize("v", [1.0, 5.0, 12.0])
def test_lean_for_turn_residual_and_sign(sigma: float, v: float) -> None:
    left = lean_for_turn(sigma, v, P)
    right = lean_for_turn(-sigma, v, P)
    assert left < 0.0 < right  # a left turn (sigma > 0) leans left: phi < 0
    assert left == pytest.approx(-right, abs=1e-14)
    assert abs(lean_residual(left, sigma, v, P)) < 1e-12
    assert abs(lean_residual(right, -sigma, v, P)) < 1e-12
    assert abs(left) < np.pi / 2
    # The quasi-static lean is a rest point of row 5: phi_ddot = 0 with u = 0.
    delta = np.arctan(P.p * sigma)
    x = np.array([0.0, 0.0, 0.0, left, 0.0, v, delta])
    assert abs(f(x, np.zeros(2), P.vector())[4]) < 1e-11


def test_lean_small_angle_limit() -> None:
    # For a gentle turn the lean tends to -atan(sigma v^2 / g).
    sigma, v = 1e-4, 3.0
    assert lean_for_turn(sigma, v, P) == pytest.approx(-np.arctan(sigma * v**2 / P.g), rel=1e-3)
    assert lean_for_turn(0.0, 5.0, P) == 0.0


def test_upright_roll_mode_is_unstable_at_sqrt_g_over_h() -> None:
    model = motorcycle_model(P)
    assert model.name == "motorcycle"
    assert (model.n, model.m) == (7, 2)
    for v in (0.5, 5.0, 10.0):
        x = np.array([1.0, -2.0, 0.3, 0.0, 0.0, v, 0.0])
        A, _ = model.jacobians(x, np.zeros(2))
        eig = np.linalg.eigvals(A)
        assert eig.real.max() == pytest.approx(np.sqrt(P.g / P.h), rel=1e-12)
        assert np.sort(eig.real)[0] == pytest.approx(-np.sqrt(P.g / P.h), rel=1e-12)


# ----------------------------------------------------------------------------- opt-in terms

KAPPA = 0.04
TERMS = [
    MotorcycleParams(kappa=KAPPA),
    MotorcycleParams(lean_steer=True),
    MotorcycleParams(kappa=KAPPA, lean_steer=True),
    MotorcycleParams(p=1.2, b=0.45, h=0.7, g=9.81, kappa=0.07, lean_steer=True),
]


@pytest.mark.parametrize("params", TERMS, ids=["kappa", "lean_steer", "both", "both_other"])
def test_jacobians_with_model_terms_match_central_differences(params: MotorcycleParams) -> None:
    for x, u in _random_points(25, seed=13):
        A, B = jacobians(x, u, params.vector())
        A_fd = _fd(lambda z, u=u: f(z, u, params.vector()), x)
        B_fd = _fd(lambda w, x=x: f(x, w, params.vector()), u)
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("params", TERMS, ids=["kappa", "lean_steer", "both", "both_other"])
def test_model_terms_rows_and_affine_form(params: MotorcycleParams) -> None:
    """Row 3 is x6 sigma, row 5 the roll equation with psi_ddot = d/dt (x6 sigma) by the
    chain rule; f = drift + G u holds (the phi_dot part of psi_ddot is drift)."""
    pp, rng = params, np.random.default_rng(4)
    for x, u in _random_points(20, seed=17):
        xd = f(x, u, pp.vector())
        x4, x5, x6, x7 = x[3], x[4], x[5], x[6]
        c4 = np.cos(x4) if pp.lean_steer else 1.0
        sigma = np.tan(x7) / (pp.p * c4)
        dsig_phi = sigma * np.tan(x4) if pp.lean_steer else 0.0
        psi_ddot = u[0] * sigma + x6 * (u[1] / (pp.p * c4 * np.cos(x7) ** 2) + dsig_phi * x5)
        phi_ddot = (
            pp.g * np.sin(x4)
            + np.cos(x4)
            * ((1 + pp.kappa + pp.h * sigma * np.sin(x4)) * sigma * x6**2 + pp.b * psi_ddot)
        ) / pp.h
        assert xd[2] == pytest.approx(x6 * sigma, rel=1e-13, abs=1e-13)
        assert xd[4] == pytest.approx(phi_ddot, rel=1e-12, abs=1e-12)
        w = rng.normal(size=2)
        np.testing.assert_allclose(
            f(x, u + w, pp.vector()) - xd, input_gain(x, pp.vector()) @ w, atol=1e-12
        )
        np.testing.assert_allclose(
            xd, drift(x, pp.vector()) + input_gain(x, pp.vector()) @ u, atol=1e-12
        )


@pytest.mark.parametrize("sigma", [0.05, 0.2, 0.7])
@pytest.mark.parametrize("v", [1.0, 5.0, 12.0])
def test_lean_for_turn_with_model_terms(sigma: float, v: float) -> None:
    pp = MotorcycleParams(kappa=KAPPA, lean_steer=True)
    phi = lean_for_turn(sigma, v, pp)
    assert -np.pi / 2 < phi < lean_for_turn(sigma, v, P) < 0.0  # kappa > 0 leans further
    assert abs(lean_residual(phi, sigma, v, pp)) < 1e-12
    delta = np.arctan(pp.p * sigma * np.cos(phi))  # the lean-steer steering angle
    x = np.array([0.0, 0.0, 0.0, phi, 0.0, v, delta])
    xd = f(x, np.zeros(2), pp.vector())
    assert abs(xd[4]) < 1e-11 and xd[2] == pytest.approx(v * sigma, rel=1e-12)


# The model as it was before the opt-in terms (kappa, lean_steer), copied verbatim: with
# the defaults f and the Jacobians must equal it bit for bit.
def _seed_f(x: np.ndarray, u: np.ndarray, p: MotorcycleParams) -> np.ndarray:
    psi, phi, phi_dot, v, delta = x[2], x[3], x[4], x[5], x[6]
    sigma = np.tan(delta) / p.p
    s4, c4 = np.sin(phi), np.cos(phi)
    roll = (p.g * s4 + c4 * (1.0 + p.h * sigma * s4) * sigma * v**2) / p.h
    d = np.array([v * np.cos(psi), v * np.sin(psi), v * sigma, phi_dot, roll, 0.0, 0.0])
    return np.asarray(d + _seed_G(x, p) @ u)


def _seed_G(x: np.ndarray, p: MotorcycleParams) -> np.ndarray:
    phi, v, delta = x[3], x[5], x[6]
    c4, c7 = np.cos(phi), np.cos(delta)
    G = np.zeros((7, 2))
    G[4, 0] = p.b * c4 * np.tan(delta) / (p.p * p.h)
    G[4, 1] = p.b * c4 * v / (p.p * p.h * c7**2)
    G[5, 0] = 1.0
    G[6, 1] = 1.0
    return G


def _seed_A(x: np.ndarray, u: np.ndarray, p: MotorcycleParams) -> np.ndarray:
    psi, phi, v, delta = x[2], x[3], x[5], x[6]
    u1, u2 = u[0], u[1]
    P_, b, h, g = p.p, p.b, p.h, p.g
    s3, c3 = np.sin(psi), np.cos(psi)
    s4, c4 = np.sin(phi), np.cos(phi)
    s7, c7 = np.sin(delta), np.cos(delta)
    sigma = np.tan(delta) / P_
    dsigma = 1.0 / (P_ * c7**2)
    K = (1.0 + h * sigma * s4) * sigma * v**2
    M = b * (u1 * sigma + u2 * v / (P_ * c7**2))
    A = np.zeros((7, 7))
    A[0, 2] = -v * s3
    A[0, 5] = c3
    A[1, 2] = v * c3
    A[1, 5] = s3
    A[2, 5] = sigma
    A[2, 6] = v * dsigma
    A[3, 4] = 1.0
    A[4, 3] = (g * c4 - s4 * (K + M) + c4 * h * sigma**2 * v**2 * c4) / h
    A[4, 5] = c4 * (2.0 * sigma * v * (1.0 + h * sigma * s4) + b * u2 / (P_ * c7**2)) / h
    dK7 = dsigma * v**2 * (1.0 + 2.0 * h * sigma * s4)
    dM7 = b * (u1 * dsigma + 2.0 * u2 * v * s7 / (P_ * c7**3))
    A[4, 6] = c4 * (dK7 + dM7) / h
    return A


@pytest.mark.parametrize(
    "params", [MotorcycleParams(), MotorcycleParams(p=1.2, b=0.45, h=0.7, g=9.81)]
)
def test_defaults_are_bit_identical_to_the_seed_model(params: MotorcycleParams) -> None:
    assert params.kappa == 0.0 and params.lean_steer is False
    for x, u in _random_points(200, seed=23):
        np.testing.assert_array_equal(f(x, u, params.vector()), _seed_f(x, u, params))
        A, B = jacobians(x, u, params.vector())
        np.testing.assert_array_equal(A, _seed_A(x, u, params))
        np.testing.assert_array_equal(B, _seed_G(x, params))
    for sigma, v in ((0.05, 5.0), (-0.3, 12.0), (1e-4, 3.0)):
        phi = lean_for_turn(sigma, v, params)
        s, c = np.sin(phi), np.cos(phi)
        seed = float(params.g * s + c * (1.0 + params.h * sigma * s) * sigma * v**2)
        assert lean_residual(phi, sigma, v, params) == seed


def test_mujoco_plant_gyro_kappa() -> None:
    """gyro_kappa of the shipped MJCF: (0.75 + 0.65) kg m^2 / (200 kg 0.55 m 0.3 m) = 0.0424."""
    from unimoto.harness.plants.motorcycle import MujocoMotorcyclePlant

    plant = MujocoMotorcyclePlant()
    assert plant.gyro_kappa == pytest.approx(1.4 / (200.0 * plant.params.h * 0.3), rel=1e-12)
    assert plant.gyro_kappa == pytest.approx(0.04, abs=0.005)
    assert plant.params.kappa == 0.0 and plant.params.lean_steer is False
