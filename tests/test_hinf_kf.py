"""H-infinity Kalman filter (eqs. 7.115-7.116): KF identity at theta = 0, refusals, inflation."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from unimoto.estimators.ekf import EKF
from unimoto.estimators.hinf_kf import HInfinityKF, hinf_condition, hinf_predict, hinf_update
from unimoto.models.base import FloatArray, wrap_angle
from unimoto.models.errors import EstimatorError
from unimoto.models.unicycle import unicycle_model

UNI = unicycle_model()
STD = np.array([0.05, 0.05, 0.05])


def random_spd(rng: np.random.Generator, n: int, scale: float) -> FloatArray:
    M = rng.standard_normal((n, n))
    return scale * (M @ M.T / n + 0.5 * np.eye(n))


def linear_system(seed: int) -> dict[str, FloatArray]:
    """A seeded 4-state, 2-input, 2-output discrete linear model with its noise matrices."""
    rng = np.random.default_rng(seed)
    n, m, k = 4, 2, 2
    F = np.eye(n) + 0.1 * rng.standard_normal((n, n))
    return {
        "F": F,
        "B": rng.standard_normal((n, m)),
        "H": rng.standard_normal((k, n)),
        "Q": random_spd(rng, n, 0.01),
        "R": random_spd(rng, k, 0.1),
        "P0": random_spd(rng, n, 1.0),
        "x0": rng.standard_normal(n),
        "u": rng.standard_normal((60, m)),
        "z": rng.standard_normal((60, k)),
    }


def run_hinf(s: dict[str, FloatArray], theta: float) -> list[tuple[FloatArray, FloatArray]]:
    """(x, P) after each predict and each update of the functional H-infinity filter."""
    x, P = s["x0"].copy(), s["P0"].copy()
    W = np.eye(len(x))
    out = []
    for u, z in zip(s["u"], s["z"], strict=True):
        x = s["F"] @ x + s["B"] @ u  # x^-(k+1) = A x + B u (7.116)
        P = hinf_predict(P, s["F"], s["Q"])
        out.append((x, P))
        x, P = hinf_update(x, P, z, s["H"], s["R"], theta, W)
        out.append((x, P))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_theta_zero_equals_filterpy_kalman_filter(seed: int) -> None:
    s = linear_system(seed)
    kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=2)
    kf.x, kf.P, kf.F, kf.B, kf.H, kf.Q, kf.R = (
        s["x0"],
        s["P0"],
        s["F"],
        s["B"],
        s["H"],
        s["Q"],
        s["R"],
    )
    ours = iter(run_hinf(s, 0.0))
    for u, z in zip(s["u"], s["z"], strict=True):
        kf.predict(u=u)
        x, P = next(ours)
        assert np.max(np.abs(x - kf.x)) < 1e-12 and np.max(np.abs(P - kf.P)) < 1e-12
        kf.update(z)
        x, P = next(ours)
        assert np.max(np.abs(x - kf.x)) < 1e-12 and np.max(np.abs(P - kf.P)) < 1e-12


def test_posterior_is_the_information_form() -> None:
    """P^- D = [P^-^-1 - theta W + C'R^-1 C]^-1 and K = P C' R^-1 (7.115), theta > 0."""
    rng = np.random.default_rng(3)
    Pm, R, W = random_spd(rng, 4, 1.0), random_spd(rng, 2, 0.1), random_spd(rng, 4, 1.0)
    C = rng.standard_normal((2, 4))
    x_minus, z = rng.standard_normal(4), rng.standard_normal(2)
    theta = 0.05
    x, P = hinf_update(x_minus, Pm, z, C, R, theta, W)
    P_info = np.linalg.inv(np.linalg.inv(Pm) - theta * W + C.T @ np.linalg.inv(R) @ C)
    assert np.max(np.abs(P - P_info)) < 1e-12
    K = P_info @ C.T @ np.linalg.inv(R)
    assert np.max(np.abs(x - (x_minus + K @ (z - C @ x_minus)))) < 1e-12


def test_small_theta_inflates_the_covariance() -> None:
    s = linear_system(0)
    kf_steps = run_hinf(s, 0.0)
    hinf_steps = run_hinf(s, 0.05)
    ratios = [
        np.trace(Ph) / np.trace(Pk) for (_, Pk), (_, Ph) in zip(kf_steps, hinf_steps, strict=True)
    ]
    assert all(r > 1.0 for r in ratios[1:])  # the first prior is the same P0
    assert ratios[-1] > 1.01  # measured 1.05
    for _, P in hinf_steps:
        assert np.linalg.eigvalsh(P)[0] > 0.0


def test_overlarge_theta_is_refused_at_run_time_naming_theta() -> None:
    s = linear_system(0)
    Pm = s["P0"]
    smallest = hinf_condition(Pm, s["H"], s["R"], 0.0, np.eye(4))
    theta = 2.0 * smallest  # pushes the smallest eigenvalue of the information matrix below 0
    assert hinf_condition(Pm, s["H"], s["R"], theta, np.eye(4)) == pytest.approx(-smallest)
    with pytest.raises(EstimatorError, match=f"theta={theta:g}"):
        hinf_update(s["x0"], Pm, s["z"][0], s["H"], s["R"], theta, np.eye(4))
    # a theta just below the bound is accepted
    x, P = hinf_update(s["x0"], Pm, s["z"][0], s["H"], s["R"], 0.9 * smallest, np.eye(4))
    assert np.all(np.isfinite(P)) and np.linalg.eigvalsh(P)[0] > 0


def test_singular_d_is_an_estimator_error_not_a_linalg_error() -> None:
    # P^- = -R / C^2 (a covariance that has run off) makes I + C'R^-1 C P^- exactly 0.
    C, R = np.array([[2.0]]), np.array([[4.0]])
    with pytest.raises(EstimatorError, match="D of eq. 7.115 is singular"):
        hinf_update(np.zeros(1), np.array([[-1.0]]), np.zeros(1), C, R, 0.0, np.eye(1))


def test_object_refuses_bad_theta() -> None:
    with pytest.raises(EstimatorError, match="theta=-0.1"):
        HInfinityKF(model=UNI, meas_std=STD, theta=-0.1)
    # at reset: 1/P0 + 1/std^2 = 100 + 400 = 500 < theta, whatever is measured
    hkf = HInfinityKF(model=UNI, meas_std=STD, theta=600.0)
    with pytest.raises(EstimatorError, match=r"theta=600 .*smallest eigenvalue -100"):
        hkf.reset(np.zeros(3), np.eye(3) * 0.01)
    # at run time: heading never measured, its information shrinks by theta each step
    hkf = HInfinityKF(model=UNI, meas_std=STD, theta=5.0, process_var=1.0)
    hkf.reset(np.zeros(3), np.eye(3) * 0.1)
    with pytest.raises(EstimatorError, match="theta=5"):
        for _ in range(200):
            hkf.predict(np.array([1.0, 0.2]), 0.01)
            hkf.update(np.zeros(2), np.array([0, 1]))


def test_object_with_theta_zero_equals_the_ekf() -> None:
    """HInfinityKF(theta = 0) and the EKF (filterpy based) agree to 1e-12, heading wrapped."""
    rng = np.random.default_rng(11)
    ekf = EKF(model=UNI, meas_std=STD, process_var=0.05)
    hkf = HInfinityKF(model=UNI, meas_std=STD, process_var=0.05)
    x0, P0 = np.array([0.0, 0.0, np.pi - 0.02]), np.diag([0.01, 0.01, 0.02])
    ekf.reset(x0, P0)
    hkf.reset(x0, P0)
    x_true = x0.copy()
    for k in range(300):
        u = np.array([1.0, 0.4 + 0.1 * np.sin(0.05 * k)])
        x_true = x_true + 0.01 * UNI.f(x_true, u)
        z = x_true + STD * rng.standard_normal(3)
        idx = np.array([0, 1, 2]) if k % 4 == 0 else np.array([1, 0])
        z = np.array([z[0], z[1], wrap_angle(z[2])])[idx]
        a, b = ekf.update(z, idx), hkf.update(z, idx)
        assert np.max(np.abs(a.x - b.x)) < 1e-12 and np.max(np.abs(a.P - b.P)) < 1e-12
        a, b = ekf.predict(u, 0.01), hkf.predict(u, 0.01)
        assert np.max(np.abs(a.x - b.x)) < 1e-12 and np.max(np.abs(a.P - b.P)) < 1e-12
    assert abs(wrap_angle(b.x[2] - wrap_angle(x_true[2]))) < 0.1


def test_object_is_the_functional_twin() -> None:
    """HInfinityKF(theta > 0) step by step equals hinf_predict / hinf_update by hand."""
    rng = np.random.default_rng(12)
    theta, q, dt = 0.02, 0.05, 0.01
    hkf = HInfinityKF(model=UNI, meas_std=STD, process_var=q, theta=theta)
    x, P = np.array([0.5, -0.2, 0.3]), np.diag([0.01, 0.01, 0.02])
    hkf.reset(x, P)
    C = np.eye(3)[:2]
    R = np.diag(STD[:2] ** 2)
    for _ in range(100):
        u = np.array([1.0, 0.3])
        A = np.eye(3) + dt * UNI.jacobians(x, u)[0]
        P = hinf_predict(P, A, q * dt * np.eye(3))
        c, s = np.cos(x[2]), np.sin(x[2])  # exact arc of the unicycle (RK4 is O(dt^5) off)
        x = x + np.array(
            [(np.sin(x[2] + 0.3 * dt) - s) / 0.3, (c - np.cos(x[2] + 0.3 * dt)) / 0.3, 0.3 * dt]
        )
        b = hkf.predict(u, dt)
        assert np.max(np.abs(b.x - x)) < 1e-11 and np.max(np.abs(b.P - P)) < 1e-12
        x = b.x  # keep the twin on the object's mean (RK4 vs exact arc differ by ~1e-13)
        z = x[:2] + STD[:2] * rng.standard_normal(2)
        x, P = hinf_update(x, P, z, C, R, theta, np.eye(3))
        b = hkf.update(z, np.array([0, 1]))
        assert np.max(np.abs(b.x - x)) < 1e-12 and np.max(np.abs(b.P - P)) < 1e-12
