"""The corrected 7-state motorcycle model: Jacobians, rows of eq. 7.71, lean, instability."""

from __future__ import annotations

import numpy as np
import pytest

from models.motorcycle import (
    MotorcycleParams,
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
        A, B = jacobians(x, u, params)
        A_fd = _fd(lambda z, u=u: f(z, u, params), x)
        B_fd = _fd(lambda w, x=x: f(x, w, params), u)
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-7)


def test_rows_match_the_hand_expanded_seed() -> None:
    """Rows 1-4, 6, 7 of eq. 7.71 as printed; row 5 as corrected in DESIGN.md 3.5."""
    for x, u in _random_points(20, seed=11):
        xd = f(x, u, P)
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
        np.testing.assert_allclose(f(x, u + w, P) - f(x, u, P), input_gain(x, P) @ w, atol=1e-12)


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
    assert abs(f(x, np.zeros(2), P)[4]) < 1e-11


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
