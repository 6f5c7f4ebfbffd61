"""The attenuation check of eq. 7.112 on linear systems where its terms are known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from unimoto.harness.output.attenuation import attenuation_check, disturbance_estimate

# scalar error dynamics e_dot = a e + b u + d: open-loop unstable, H-infinity gain
A_, B_, Q_, R_, RHO = 0.5, 1.0, 10.0, 0.1, 2.0
C_ = 2 * B_**2 / R_ - 1 / RHO**2
# eq. 7.102 in one dimension: 2 a P + q - P^2 (2 b^2 / r - 1 / rho^2) = 0
P_ = (2 * A_ + math.sqrt(4 * A_**2 + 4 * C_ * Q_)) / (2 * C_)


def scalar_zoh_run(h: float, T: float, d0: float, e0: float, gain: float):
    """Exact samples of e_dot = a e + b u_k + d0 with u_k = -gain e_k held over [t_k, t_k+1];
    returns t, e, u and the exact int_0^T q e^2 dt."""
    n = int(round(T / h))
    t = np.arange(n + 1) * h
    e = np.empty(n + 1)
    u = np.empty(n + 1)
    e[0] = e0
    phi = math.exp(A_ * h)
    int_qe2 = 0.0
    for k in range(n):
        u[k] = -gain * e[k]
        c = -(B_ * u[k] + d0) / A_  # e(s) = c + (e_k - c) exp(a s) on the interval
        dk = e[k] - c
        int_qe2 += Q_ * (
            c * c * h + 2 * c * dk * (phi - 1) / A_ + dk * dk * (phi * phi - 1) / (2 * A_)
        )
        e[k + 1] = c + dk * phi
    u[n] = u[n - 1]
    return t, e, u, int_qe2


def check(t, e, u, rho=RHO):
    N = len(t)
    one = np.ones((N, 1, 1))
    return attenuation_check(
        t, e[:, None], u[:, None], np.zeros((N, 1)), P_ * one, A_ * one, B_ * one,
        np.array([[Q_]]), rho,
    )  # fmt: skip


def test_the_riccati_solution_solves_the_scalar_are() -> None:
    assert 2 * A_ * P_ + Q_ - P_**2 * C_ == pytest.approx(0.0, abs=1e-12)


def test_terms_equal_their_exact_values_on_the_h_infinity_loop() -> None:
    h, T, d0, e0 = 0.01, 5.0, 0.3, 0.2
    t, e, u, int_qe2 = scalar_zoh_run(h, T, d0, e0, B_ * P_ / R_)
    out = check(t, e, u)
    np.testing.assert_allclose(out.d[:, 0], d0, rtol=1e-4)  # midpoint rule, O(h^2)
    # P constant: the frozen-P increments telescope to P (e_T^2 - e_0^2) = 2V(T) - 2V(0)
    exact_lhs = P_ * (e[-1] ** 2 - e0**2) + int_qe2
    assert out.lhs[-1] == pytest.approx(exact_lhs, rel=1e-3)  # trapezoid: (lambda h)^2 / 12
    assert out.d_energy[-1] == pytest.approx(d0**2 * T, rel=1e-5)
    assert out.rhs[-1] == pytest.approx(RHO**2 * d0**2 * T, rel=1e-5)
    assert out.ratio == pytest.approx(exact_lhs / (RHO**2 * d0**2 * T), rel=1e-3)
    assert out.held == 1.0 and out.held_pointwise == 1.0
    assert out.jumps.sum() == 0.0 and out.ratio_with_jumps == out.ratio
    # smallest constant rho of the running inequality, from the exact running sums
    lhs_k = P_ * (e[1:] ** 2 - e0**2) + np.cumsum(
        [Q_ * h * (e[k] ** 2 + e[k + 1] ** 2) / 2 for k in range(len(t) - 1)]
    )
    rho_min = math.sqrt(np.max(lhs_k / (d0**2 * t[1:])))
    assert out.rho_min == pytest.approx(rho_min, rel=2e-3)
    assert out.rho_min < RHO


def test_the_gap_is_the_square_of_eqs_7_107_to_7_110() -> None:
    # continuous state feedback: 2V(T) + int e'Qe - rho^2 int d^2 = -int (rho d - P e / rho)^2;
    # with the input held over h = 1 ms the loop is that to O(h)
    h, T, d0, e0 = 0.001, 5.0, 0.3, 0.2
    t, e, u, _ = scalar_zoh_run(h, T, d0, e0, B_ * P_ / R_)
    out = check(t, e, u)
    sq = (RHO * d0 - P_ * e / RHO) ** 2
    gap = -np.sum(0.5 * h * (sq[:-1] + sq[1:]))
    assert out.lhs[-1] - out.rhs[-1] == pytest.approx(gap, rel=1e-3)


def test_an_open_loop_run_breaks_the_promise() -> None:
    t, e, u, _ = scalar_zoh_run(0.01, 5.0, 0.0, 0.2, 0.0)  # no feedback, no disturbance
    out = check(t, e, u)
    assert out.held < 0.01
    assert out.rho_min > 100.0  # only numerical dust in d to set against the growth
    np.testing.assert_allclose(out.d, 0.0, atol=1e-4)


def test_lqr_promises_no_finite_attenuation() -> None:
    t, e, u, _ = scalar_zoh_run(0.01, 2.0, 0.3, 0.2, B_ * P_ / R_)
    out = check(t, e, u, rho=math.inf)
    assert math.isnan(out.ratio) and out.held == 1.0 and math.isfinite(out.rho_min)


def test_the_disturbance_estimate_is_second_order_in_the_step() -> None:
    # 2-D linear system with held input and d(t) = (sin 2t, cos 3t): error of the
    # estimate against d at the interval's midpoint shrinks 4x per halving of h
    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    B = np.array([[0.0], [1.0]])

    def d_of(t: float) -> np.ndarray:
        return np.array([np.sin(2 * t), np.cos(3 * t)])

    def err(h: float) -> float:
        n = int(round(2.0 / h))
        t = np.arange(n + 1) * h
        e = np.zeros((n + 1, 2))
        e[0] = [0.3, -0.1]
        u = np.column_stack((np.sin(t),))
        sub = 50
        hs = h / sub
        for k in range(n):  # RK4 on fine substeps, u held
            x = e[k]
            for i in range(sub):
                s = t[k] + i * hs

                def f(s: float, x: np.ndarray, k: int = k) -> np.ndarray:
                    return A @ x + B[:, 0] * u[k, 0] + d_of(s)

                k1 = f(s, x)
                k2 = f(s + hs / 2, x + hs / 2 * k1)
                k3 = f(s + hs / 2, x + hs / 2 * k2)
                k4 = f(s + hs, x + hs * k3)
                x = x + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            e[k + 1] = x
        N = n + 1
        d = disturbance_estimate(
            t, e, u, np.zeros((N, 1)), np.broadcast_to(A, (n, 2, 2)), np.broadcast_to(B, (n, 2, 1))
        )
        mid = np.array([d_of(s) for s in t[:-1] + h / 2])
        return float(np.max(np.abs(d - mid)))

    e1, e2 = err(0.02), err(0.01)
    assert e1 < 1e-3
    assert 3.5 < e1 / e2 < 4.5
