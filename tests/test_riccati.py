"""The H-infinity Riccati solver (eq. 7.102): residuals, agreement with scipy, refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from unimoto.controllers.riccati import (
    from_eq_7_19,
    lyapunov,
    min_rho,
    riccati_s,
    solve_are,
    solve_hinf_are,
)
from unimoto.models import unicycle
from unimoto.models.errors import RiccatiCheck, RiccatiInfeasible

R_U = 0.1  # control weight r of the unicycle tests
Q3 = 10.0 * np.eye(3)


def unicycle_ab(theta: float, v: float, omega: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    return unicycle.jacobians(np.array([0.0, 0.0, theta]), np.array([v, omega]))


def unicycle_points(seed: int, count: int = 5) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [unicycle_ab(rng.uniform(-np.pi, np.pi), rng.uniform(0.5, 2.0)) for _ in range(count)]


def random_7(seed: int, count: int = 4) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(rng.normal(size=(7, 7)), rng.normal(size=(7, 2))) for _ in range(count)]


def abs_residual(A, B, Q, P, *, r, rho, L=None):
    """A'P + PA + Q - P((2/r) BB' - (1/rho^2) LL')P, written out independently."""
    n = A.shape[0]
    L = np.eye(n) if L is None else L
    dist = 0.0 if math.isinf(rho) else 1.0 / rho**2
    return A.T @ P + P @ A + Q - P @ ((2.0 / r) * B @ B.T - dist * L @ L.T) @ P


def rel_residual(A, B, Q, P, *, r, rho):
    Res = abs_residual(A, B, Q, P, r=r, rho=rho)
    S = riccati_s(B, r=r, rho=rho)
    scale = np.linalg.norm(Q) + np.linalg.norm(A.T @ P + P @ A) + np.linalg.norm(P @ S @ P)
    return np.linalg.norm(Res) / scale


def scipy_care(A, B, Q, *, r, rho, L=None):
    """The docs/mathematics.md mapping onto scipy, called raw (no checks)."""
    n, m = B.shape
    L = np.eye(n) if L is None else L
    Baug = np.hstack([B, L])
    R = np.diag(np.r_[np.full(m, r / 2.0), np.full(L.shape[1], -(rho**2))])
    return scipy.linalg.solve_continuous_are(A, Baug, Q, R)


def rel(X, Y):
    return np.linalg.norm(X - Y) / np.linalg.norm(Y)


# (A, B), Q, rho: unicycle points at rho = 10 (min_rho ~ sqrt(10) / v <= 6.4 there) and
# random 7-state systems at twice their own bound (which ranges over 3.5-33 for these seeds).
CASES = [(ab, Q3, 10.0) for ab in unicycle_points(1)] + [
    ((A, B), 10.0 * np.eye(7), 2.0 * min_rho(A, B, 10.0 * np.eye(7), r=R_U)) for A, B in random_7(2)
]


@pytest.mark.parametrize("method", ["fast", "scipy"])
def test_residual_and_stability(method):
    for (A, B), Q, rho in CASES:
        sol = solve_hinf_are(A, B, Q, r=R_U, rho=rho, method=method)
        assert sol.residual < 1e-9
        assert rel_residual(A, B, Q, sol.P, r=R_U, rho=rho) < 1e-9
        np.testing.assert_array_equal(sol.P, sol.P.T)
        assert np.linalg.eigvalsh(sol.P)[0] > 0.0
        Ac = A - riccati_s(B, r=R_U, rho=rho) @ sol.P
        assert np.max(np.linalg.eigvals(Ac).real) < 0.0


def test_fast_equals_scipy():
    for (A, B), Q, rho in CASES:
        fast = solve_hinf_are(A, B, Q, r=R_U, rho=rho)
        assert fast.method == "schur"
        assert rel(fast.P, scipy_care(A, B, Q, r=R_U, rho=rho)) < 1e-9


def test_scipy_pitfall_reproduced_and_refused():
    """docs/mathematics.md: scipy returns a wrong P at rho = 1 and 0.5 without raising.

    Whether scipy sees the eigenvalues on the axis itself depends on the rounding of the
    BLAS and SIMD kernels: with AVX-512 (OpenBLAS SkylakeX) it returns the wrong P at
    both; with AVX2 only (Haswell) it raises at rho = 1 and returns the wrong P at 0.5.
    Where it returns a P, that P is wrong by these margins; either way both methods here
    refuse, and the pitfall shows at rho = 0.5 on both kinds."""
    A, B = unicycle_ab(0.3, 1.0)
    returned = []
    for rho in (1.0, 0.5):
        try:
            P = scipy_care(A, B, Q3, r=R_U, rho=rho)  # the pitfall: no error...
        except np.linalg.LinAlgError:
            P = None  # ...unless this machine's rounding lets scipy see the axis
        if P is not None:
            returned.append(rho)
            assert np.linalg.eigvalsh(0.5 * (P + P.T))[0] < -1e4
            assert np.linalg.norm(abs_residual(A, B, Q3, P, r=R_U, rho=rho)) > 1e8
        for method in ("fast", "scipy"):
            with pytest.raises(RiccatiInfeasible) as exc:
                solve_hinf_are(A, B, Q3, r=R_U, rho=rho, method=method)
            assert exc.value.rho == rho
            # fast: the pair on the axis; scipy: its wrong P's residual (1.0), or its error
            want = RiccatiCheck.IMAGINARY_AXIS
            if method == "scipy":
                want = RiccatiCheck.RESIDUAL if P is not None else RiccatiCheck.SCIPY
            assert exc.value.check is want
            assert exc.value.value <= exc.value.threshold or method == "scipy"
    assert 0.5 in returned
    # Between the two failure modes scipy raises itself (with AVX-512; with AVX2 only it
    # returns a wrong P at 1.5); the fast solver refuses on the axis either way.
    for rho in (1.5, 3.0):
        with pytest.raises(RiccatiInfeasible, match="imaginary axis") as exc:
            solve_hinf_are(A, B, Q3, r=R_U, rho=rho)
        e = exc.value
        assert e.check is RiccatiCheck.IMAGINARY_AXIS and e.value <= e.threshold
        assert f"{e.value:.1e}" in e.reason and f"{e.threshold:.1e}" in e.reason
        with pytest.raises(RiccatiInfeasible) as exc:
            solve_hinf_are(A, B, Q3, r=R_U, rho=rho, method="scipy")
        assert exc.value.check in (RiccatiCheck.SCIPY, RiccatiCheck.RESIDUAL)
        assert exc.value.check is RiccatiCheck.SCIPY or exc.value.value > 0.5
    # From rho = 5 on scipy is right and both agree.
    fast = solve_hinf_are(A, B, Q3, r=R_U, rho=5.0)
    assert rel(fast.P, scipy_care(A, B, Q3, r=R_U, rho=5.0)) < 1e-9


def test_min_rho_bracket():
    A, B = unicycle_ab(0.3, 1.0)
    A7, B7 = random_7(3, count=1)[0]
    for A_, B_, Q in ((A, B, Q3), (A7, B7, 10.0 * np.eye(7))):
        rs = min_rho(A_, B_, Q, r=R_U)
        solve_hinf_are(A_, B_, Q, r=R_U, rho=rs * (1 + 1e-2))  # feasible: no raise
        with pytest.raises(RiccatiInfeasible):
            solve_hinf_are(A_, B_, Q, r=R_U, rho=rs * (1 - 1e-2))


def test_min_rho_scales_with_sqrt_q():
    A, B = unicycle_ab(0.3, 1.0)
    base = min_rho(A, B, Q3, r=R_U)
    for c in (0.1, 10.0):
        # Exact: (cQ, c r, rho) is (Q, r, rho / sqrt(c)) with P scaled by c.
        assert min_rho(A, B, c * Q3, r=c * R_U) == pytest.approx(math.sqrt(c) * base, rel=3e-3)
        # Measured: at fixed r the unicycle's bound depends little on r (~ sqrt(q) / v), so
        # it scales nearly like sqrt(q) (off by 2.2 % at c = 0.1, 0.3 % at c = 10).
        assert min_rho(A, B, c * Q3, r=R_U) == pytest.approx(math.sqrt(c) * base, rel=3e-2)
    assert base == pytest.approx(math.sqrt(10.0), rel=1e-2)  # measured 3.172 at v = 1


def test_min_rho_not_stabilizable():
    A, B = unicycle_ab(0.3, 0.0)  # v = 0: the lateral direction is not reachable
    with pytest.raises(RiccatiInfeasible, match="LQR") as exc:
        min_rho(A, B, Q3, r=R_U)
    assert exc.value.check is RiccatiCheck.IMAGINARY_AXIS  # carried from the LQR refusal
    with pytest.raises(RiccatiInfeasible) as exc:
        solve_hinf_are(A, B, Q3, r=R_U, rho=math.inf)
    # The double eigenvalue 0 of the unreachable direction, split by rounding into +-5e-8:
    # its condition s ~ 1e-8 puts that within the rounding bound.
    e = exc.value
    assert e.check is RiccatiCheck.IMAGINARY_AXIS and e.value <= e.threshold < 1e-3


def test_badly_scaled_problem_is_solved_as_the_well_scaled_one():
    """A diagonal change of state x = T z scales H's norm by ~1e12, not its eigenvalues.

    With z the state, A_z = T^-1 A T, S_z = T^-1 S T^-T, Q_z = T' Q T and P_z = T' P T.
    The former test, |Re| <= 1e-11 (1 + ||H||_F), refused these; the Hamiltonian is now
    balanced first and the rounding bound is the eigenvalue's own.
    """
    T = np.diag([1e-6, 1.0, 1e6])
    Ti = np.linalg.inv(T)
    for (A, B), Q, rho in CASES[:5]:
        S = riccati_s(B, r=R_U, rho=rho)
        P = solve_hinf_are(A, B, Q, r=R_U, rho=rho).P
        Hz = np.block([[Ti @ A @ T, -Ti @ S @ Ti], [-T @ Q @ T, -(Ti @ A @ T).T]])
        assert np.linalg.norm(Hz) > 1e10
        sol = solve_are(Ti @ A @ T, Ti @ S @ Ti, T @ Q @ T)
        assert rel(Ti @ sol.P @ Ti, P) < 1e-9


def test_semidefinite_solution_is_named():
    """A = diag(-1, 1), S = I, Q = diag(0, 1): the stable, unweighted state gets P_11 = 0."""
    with pytest.raises(RiccatiInfeasible) as exc:
        solve_are(np.diag([-1.0, 1.0]), np.eye(2), np.diag([0.0, 1.0]))
    e = exc.value
    assert e.check is RiccatiCheck.SEMIDEFINITE
    assert "a stabilizing solution exists but is only semidefinite" in e.reason
    assert "needs P > 0" in e.reason
    assert e.value == pytest.approx(0.0, abs=1e-15) and e.threshold < 0.0


def test_newton_refinement_keys_on_the_check_not_the_text(monkeypatch):
    """CAREX 7 (B = [1e-6; 0]): the Schur P misses the residual and Newton refines it.

    The refinement follows from the check code the kernel returns: with every refusal's
    text replaced (the one table of reasons), the same solution comes out the same way.
    """
    A, S, Q = np.diag([1.0, -2.0]), np.diag([1e-12, 0.0]), np.ones((2, 2))
    sol = solve_are(A, S, Q)
    assert sol.method == "schur+newton" and sol.residual <= 1e-9
    from unimoto.controllers import riccati

    reworded = {
        code: (check, lambda f, n: "reworded") for code, (check, _) in riccati._REASONS.items()
    }
    monkeypatch.setattr(riccati, "_REASONS", reworded)
    again = solve_are(A, S, Q)
    assert again.method == "schur+newton"
    np.testing.assert_array_equal(again.P, sol.P)
    with pytest.raises(RiccatiInfeasible, match="reworded"):
        solve_are(np.diag([-1.0, 1.0]), np.eye(2), np.diag([0.0, 1.0]))


def test_eq_7_19_mapping():
    """Eq. 7.19 literally (S = BB'/r - LL'/(2 rho^2)) equals eq. 7.102 at (2r, sqrt(2) rho)."""
    for (A, B), Q, rho in CASES:
        n, m = B.shape
        R = np.diag(np.r_[np.full(m, R_U), np.full(n, -2.0 * rho**2)])
        P719 = scipy.linalg.solve_continuous_are(A, np.hstack([B, np.eye(n)]), Q, R)
        r2, rho2 = from_eq_7_19(R_U, rho)
        assert (r2, rho2) == pytest.approx((2 * R_U, math.sqrt(2) * rho))
        assert rel(solve_hinf_are(A, B, Q, r=r2, rho=rho2).P, P719) < 1e-9


def test_lqr_equals_scipy_care():
    for (A, B), Q, _rho in CASES:
        m = B.shape[1]
        P_lqr = scipy.linalg.solve_continuous_are(A, B, Q, (R_U / 2) * np.eye(m))
        for method in ("fast", "scipy"):
            sol = solve_hinf_are(A, B, Q, r=R_U, rho=math.inf, method=method)
            assert rel(sol.P, P_lqr) < 1e-9
        # rho -> inf is continuous: rho = 1e6 differs by O(1/rho^2).
        assert rel(solve_hinf_are(A, B, Q, r=R_U, rho=1e6).P, P_lqr) < 1e-8


def test_newton_warm_start_converges_to_the_same_p():
    rng = np.random.default_rng(4)
    for (A, B), Q, rho in CASES:
        P0 = solve_hinf_are(A, B, Q, r=R_U, rho=rho).P
        A2 = A + 1e-3 * rng.normal(size=A.shape)  # one control step later
        B2 = B + 1e-3 * rng.normal(size=B.shape)
        warm = solve_hinf_are(A2, B2, Q, r=R_U, rho=rho, P0=P0, method="newton")
        cold = solve_hinf_are(A2, B2, Q, r=R_U, rho=rho)
        assert warm.method == "newton" and 1 <= warm.iterations <= 4
        assert rel(warm.P, cold.P) < 1e-9
        assert warm.residual < 1e-9


def test_newton_from_non_stabilizing_start_falls_back():
    A, B = random_7(5, count=1)[0]
    Q = 10.0 * np.eye(7)
    assert np.max(np.linalg.eigvals(A).real) > 0  # P0 = 0 is not stabilizing
    sol = solve_hinf_are(A, B, Q, r=R_U, rho=10.0, P0=np.zeros((7, 7)), method="newton")
    assert sol.method == "schur"
    assert rel(sol.P, scipy_care(A, B, Q, r=R_U, rho=10.0)) < 1e-9


@pytest.mark.parametrize("n", [3, 7])
def test_lyapunov_both_branches(n):
    rng = np.random.default_rng(n)
    M = rng.normal(size=(n, n)) - 3.0 * np.eye(n)
    C = rng.normal(size=(n, n))
    C = C + C.T
    X = lyapunov(M, C)
    assert np.linalg.norm(M.T @ X + X @ M - C) < 1e-12 * np.linalg.norm(C) * n


def test_custom_l():
    """A disturbance input L (n x q) other than I, against the raw scipy mapping."""
    A, B = unicycle_ab(0.7, 1.3)
    L = np.array([[1.0], [2.0], [0.5]])
    sol = solve_hinf_are(A, B, Q3, r=R_U, rho=3.0, L=L)
    assert rel(sol.P, scipy_care(A, B, Q3, r=R_U, rho=3.0, L=L)) < 1e-9
    assert np.linalg.norm(
        abs_residual(A, B, Q3, sol.P, r=R_U, rho=3.0, L=L)
    ) < 1e-9 * np.linalg.norm(sol.P)


def test_shape_errors_name_the_argument():
    A, B = unicycle_ab(0.3, 1.0)
    with pytest.raises(ValueError, match="^A "):
        solve_hinf_are(A[:2], B, Q3, r=R_U, rho=10.0)
    with pytest.raises(ValueError, match="^B "):
        solve_hinf_are(A, B[:2], Q3, r=R_U, rho=10.0)
    with pytest.raises(ValueError, match="^Q "):
        solve_hinf_are(A, B, np.eye(2), r=R_U, rho=10.0)
    with pytest.raises(ValueError, match="^L "):
        solve_hinf_are(A, B, Q3, r=R_U, rho=10.0, L=np.eye(2))
    with pytest.raises(ValueError, match="^P0 "):
        solve_hinf_are(A, B, Q3, r=R_U, rho=10.0, P0=np.eye(4))
    with pytest.raises(ValueError, match="^r "):
        solve_hinf_are(A, B, Q3, r=0.0, rho=10.0)
    with pytest.raises(ValueError, match="^rho "):
        solve_hinf_are(A, B, Q3, r=R_U, rho=-1.0)
    with pytest.raises(ValueError, match="method"):
        solve_hinf_are(A, B, Q3, r=R_U, rho=10.0, method="qz")  # type: ignore[arg-type]
