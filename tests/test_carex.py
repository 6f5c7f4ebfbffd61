"""The Riccati solver on the CAREX collection: solved to scipy's decimals, or refused truly.

CAREX: P. Benner, A. J. Laub, V. Mehrmann, "A collection of benchmark examples for the
numerical solution of algebraic Riccati equations I: continuous-time case", Tech. Report
SPC 95_22, TU Chemnitz-Zwickau, 1995; its examples with their default parameters, as
scipy's own tests have them (scipy/linalg/tests/test_solvers.py, TestSolveContinuousAre,
with each case's required decimals `min_decimal`, None where scipy itself fails). The
CARE is A'X + XA - X B R^-1 B' X + Q = 0: `solve_are` with S = B R^-1 B'.

Each example is either solved, with scipy's residual test at scipy's decimals (our own
relative residual where scipy has none) and scipy's answer where scipy is right, or
refused by a named check whose claim the test verifies independently:

  CAREX  n    outcome here   why
  1-3,5  2-9  solved
  2      2    semidefinite   the stabilizing X has a zero eigenvalue (on AVX2-only CPUs
                             the computed P passes Cholesky: solved, singular to rounding)
  4      8    indefinite     Q is indefinite, so is the stabilizing X (min eig -2.5e-2)
  6      30   semidefinite
  7      2    solved         (scipy: bad residual; here Newton-refined)
  8-10   2    solved
  11     2    imaginary axis det(sI - H) = (s^2 + 1)^2: no stabilizing solution exists
  12     3    symmetry       ||X|| ~ 6e12: P = U2 U1^-1 keeps about 3 digits (scipy fails too)
  13     4    solved         ||H||_F ~ 1e12, balanced (refused as "imaginary axis" before)
  14     4    symmetry       closed-loop eigenvalue Re -5e-13: X is determined to ~1e-3
  15     39   semidefinite
  16     64   solved
  17     21   residual       ||X|| ~ 2.4e9: relative residual 7e-8 > 1e-9 (scipy 1e-7)
  18     100  semidefinite
  19     60   solved         (scipy: bad residual)
  20     421  imaginary axis eigenvalues with condition ~1e-9: rounding may move them past the axis

The five large examples (6, 15, 18, 19, 20) are read from the data files scipy installs
with its tests; they are skipped where those are absent.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from unimoto.controllers.riccati import (
    IMAG_AXIS_MARGIN,
    PSD_TOL,
    SYMMETRY_TOL,
    residual_of,
    solve_are,
)
from unimoto.models.errors import RiccatiCheck, RiccatiInfeasible

EPS = float(np.finfo(np.float64).eps)
Case = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _m(rows: list[list[float]]) -> np.ndarray:
    return np.array(rows, dtype=np.float64)


def _inline() -> dict[int, Case]:
    """The small CAREX examples, (A, B, Q, R), by example number."""
    i = np.eye
    c: dict[int, Case] = {}
    c[1] = (_m([[0, 1], [0, 0]]), _m([[0], [1]]), np.diag([1.0, 2.0]), i(1))
    c[2] = (_m([[4, 3], [-4.5, -3.5]]), _m([[1], [-1]]), _m([[9, 6], [6, 4]]), i(1))
    c[3] = (
        _m([[0, 1, 0, 0], [0, -1.89, 0.39, -5.53], [0, -0.034, -2.98, 2.43],
            [0.034, -0.0011, -0.99, -0.21]]),
        _m([[0, 0], [0.36, -1.6], [-0.95, -0.032], [0.03, 0]]),
        _m([[2.313, 2.727, 0.688, 0.023], [2.727, 4.271, 1.148, 0.323],
            [0.688, 1.148, 0.313, 0.102], [0.023, 0.323, 0.102, 0.083]]),
        i(2),
    )  # fmt: skip
    a4 = np.diag([-0.991, -1.051, -1.118, -1.548, -1.64, -1.721, -1.823, -1.943])
    a4 += np.diag([0.529, 0.596, 0.596, 0.718, 0.799, 0.901, 1.021], 1)
    a4 += np.diag([0.522, 0.522, 0.522, 0.922, 0.922, 0.922, 0.922], -1)
    q4 = np.diag([1.0, 1, 1, 1, 0.1, 0.1, 0.1, 0.1])
    for r, s, v in ((0, 4, 0.5), (0, 7, 0.1), (1, 4, 0.1), (2, 5, 0.5)):
        q4[r, s] = q4[s, r] = v
    b4 = 1e-3 * _m([[3.84, 4.00, 37.60, 3.08, 2.36, 2.88, 3.08, 3.00],
                    [-2.88, -3.04, -2.80, -2.32, -3.32, -3.82, -4.12, -3.96]]).T  # fmt: skip
    c[4] = (a4, b4, q4, i(2))
    a5 = np.zeros((9, 9))
    a5[:5, :5] = [
        [-4.019, 5.120, 0, 0, -2.082],
        [-0.346, 0.986, 0, 0, -2.340],
        [-7.909, 15.407, -4.069, 0, -6.450],
        [-21.816, 35.606, -0.339, -3.870, -17.800],
        [-60.196, 98.188, -7.907, 0.340, -53.008],
    ]
    a5[:5, 8] = [0.870, 0.970, 2.680, 7.390, 20.400]
    a5[5, [4, 5, 7]] = [94.0, -147.2, 53.2]
    a5[6, [5, 6]] = [94.0, -147.2]
    a5[7, [5, 7]] = [12.8, -31.6]
    a5[8, [4, 7, 8]] = [12.8, 18.8, -31.6]
    b5 = np.zeros((9, 3))
    b5[:5] = [[0.010, -0.011, -0.151], [0.003, -0.021, 0], [0.009, -0.059, 0],
              [0.024, -0.162, 0], [0.068, -0.445, 0]]  # fmt: skip
    c[5] = (a5, b5, i(9), i(3))
    c[7] = (np.diag([1.0, -2.0]), _m([[1e-6], [0]]), np.ones((2, 2)), i(1))
    c[8] = (
        np.diag([-0.1, -0.02]),
        _m([[0.1, 0], [0.001, 0.01]]),
        _m([[100, 1000], [1000, 10000]]),
        np.ones((2, 2)) + np.diag([1e-6, 0]),
    )
    c[9] = (_m([[0, 1e6], [0, 0]]), _m([[0], [1]]), i(2), i(1))
    c[10] = (_m([[1.0000001, 1], [1, 1.0000001]]), i(2), i(2), i(2))
    c[11] = (_m([[3, 1], [4, 2]]), _m([[1], [1]]), _m([[-11, -5], [-5, -2]]), i(1))
    w12 = _m([[1, -2, -2], [-2, 1, -2], [-2, -2, 1]])
    c[12] = (
        _m([[7e6, 2e6, 0], [2e6, 6e6, -2e6], [0, -2e6, 5e6]]) / 3.0,
        i(3),
        w12 @ np.diag([1e-6, 1.0, 1e6]) @ w12 / 9.0,
        1e6 * i(3),
    )
    c[13] = (
        _m([[0, 0.4, 0, 0], [0, 0, 0.345, 0], [0, -0.524e6, -0.465e6, 0.262e6],
            [0, 0, 0, -1e6]]),
        _m([[0], [0], [0], [1e6]]),
        np.diag([1.0, 0, 1, 0]),
        i(1),
    )  # fmt: skip
    c[14] = (
        _m([[-1e-6, 1, 0, 0], [-1, -1e-6, 0, 0], [0, 0, 1e-6, 1], [0, 0, -1, 1e-6]]),
        np.ones((4, 1)),
        np.ones((4, 4)),
        i(1),
    )
    a16 = -2.0 * i(64) + i(64, k=1) + i(64, k=-1)
    a16[0, 63] = a16[63, 0] = 1.0
    c[16] = (a16, i(64), i(64), i(64))
    b17 = np.zeros((21, 1))
    b17[20, 0] = 1.0
    q17 = np.zeros((21, 21))
    q17[0, 0] = 1.0
    c[17] = (i(21, k=1), b17, q17, i(1))
    return c


INLINE = _inline()
DATA = Path(scipy.linalg.__file__).parent / "tests" / "data"
NUMBERS = list(range(1, 21))

# scipy's min_decimal per example (None: scipy marks the example a known failure).
MIN_DECIMAL = dict(
    zip(
        NUMBERS,
        (14, 12, 13, 14, 11, 6, None, 5, 7, 14, 14, None, 9, 14, 13, 14, None, 12, None, None),
        strict=True,
    )
)
# What the solver does with each example here (tests/test_carex.py's table above).
SOLVED = {1, 3, 5, 7, 8, 9, 10, 13, 16, 19}
REFUSED = {
    2: RiccatiCheck.SEMIDEFINITE,
    4: RiccatiCheck.INDEFINITE,
    6: RiccatiCheck.SEMIDEFINITE,
    11: RiccatiCheck.IMAGINARY_AXIS,
    12: RiccatiCheck.SYMMETRY,
    14: RiccatiCheck.SYMMETRY,
    15: RiccatiCheck.SEMIDEFINITE,
    17: RiccatiCheck.RESIDUAL,
    18: RiccatiCheck.SEMIDEFINITE,
    20: RiccatiCheck.IMAGINARY_AXIS,
}


def carex(k: int) -> Case:
    """CAREX example k as (A, B, Q, R) float arrays."""
    if k in INLINE:
        return INLINE[k]
    path = DATA / f"carex_{k}_data.npz"
    if not path.exists():
        pytest.skip(f"{path} not installed with scipy")
    with np.load(path) as f:
        return tuple(np.atleast_2d(np.asarray(f[x], dtype=np.float64)) for x in "ABQR")  # type: ignore[return-value]


def g_matrix(B: np.ndarray, R: np.ndarray) -> np.ndarray:
    return B @ np.linalg.solve(R, B.T)


def hamiltonian(A: np.ndarray, G: np.ndarray, Q: np.ndarray) -> np.ndarray:
    return np.block([[A, -G], [-Q, -A.T]])


def scipy_x(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    X = scipy.linalg.solve_continuous_are(A, B, Q, R)
    return 0.5 * (X + X.T)


# Refused examples whose verdict the last bits decide (see the test of definiteness).
ROUNDING_DECIDES = {2}


def test_the_table_covers_the_collection() -> None:
    assert SOLVED.isdisjoint(REFUSED) and SOLVED | set(REFUSED) == set(NUMBERS)


@pytest.mark.parametrize("k", sorted(SOLVED))
def test_solved_to_scipys_decimals(k: int) -> None:
    A, B, Q, R = carex(k)
    G = g_matrix(B, R)
    sol = solve_are(A, G, Q)
    X = sol.P
    dec = MIN_DECIMAL[k]
    if dec is not None:
        # scipy's own test: X A + A'X + Q - X B R^-1 B' X = 0 to `dec` decimals.
        res = X @ A + A.T @ X + Q - (X @ B) @ np.linalg.solve(R, (X @ B).T)
        np.testing.assert_array_almost_equal(res, np.zeros_like(res), decimal=dec)
        # and scipy's answer, where scipy is right (measured: 2e-11 at most)
        Xs = scipy_x(A, B, Q, R)
        assert np.linalg.norm(X - Xs) <= 1e-9 * np.linalg.norm(Xs)
    else:  # scipy fails these; our own relative residual, computed again here
        assert residual_of(A, G, Q, X) <= 1e-9
    np.testing.assert_array_equal(X, X.T)
    assert np.linalg.eigvalsh(X)[0] > 0.0
    assert np.max(np.linalg.eigvals(A - G @ X).real) < 0.0


def _refusal(k: int) -> tuple[Case, RiccatiInfeasible]:
    A, B, Q, R = carex(k)
    with pytest.raises(RiccatiInfeasible) as info:
        solve_are(A, g_matrix(B, R), Q)
    exc = info.value
    assert exc.check is REFUSED[k], exc.reason
    return (A, B, Q, R), exc


@pytest.mark.parametrize("k", sorted(k for k, c in REFUSED.items() if c.name.endswith("DEFINITE")))
def test_refused_as_semidefinite_or_indefinite_truly(k: int) -> None:
    """A stabilizing solution exists (scipy's, checked here) and its definiteness is as said.

    CAREX 2's X has an exact zero eigenvalue: whether the Cholesky test of the computed P
    fails (the refusal) or passes depends on the last bits, which differ between CPUs
    (it fails with AVX-512 BLAS kernels, passes with AVX2 ones). Where it passes, the P
    returned must be that X, singular to rounding: it is compared with scipy's instead."""
    A, B, Q, R = carex(k)
    G = g_matrix(B, R)
    if k in ROUNDING_DECIDES:
        try:
            sol = solve_are(A, G, Q)
        except RiccatiInfeasible:
            pass
        else:
            X = scipy_x(A, B, Q, R)
            assert np.linalg.norm(sol.P - X) <= 1e-9 * np.linalg.norm(X)
            eig = np.linalg.eigvalsh(sol.P)
            assert abs(eig[0]) <= 1e-12 * eig[-1]  # measured: 0.0
            return
    (A, B, Q, R), exc = _refusal(k)
    X = scipy_x(A, B, Q, R)
    res = X @ A + A.T @ X + Q - X @ G @ X  # X solves the CARE, to scipy's decimals
    np.testing.assert_array_almost_equal(res, np.zeros_like(res), decimal=MIN_DECIMAL[k])
    assert np.max(np.linalg.eigvals(A - G @ X).real) < 0.0  # and it is stabilizing
    eig = np.linalg.eigvalsh(X)
    top = np.max(np.abs(eig))
    assert f"{exc.value:.2e}" in exc.reason and "P > 0" in exc.reason
    assert exc.value == pytest.approx(eig[0], abs=1e-9 * top)
    if exc.check is RiccatiCheck.SEMIDEFINITE:
        assert "only semidefinite" in exc.reason
        assert abs(eig[0]) <= 1e-10 * top  # scipy's: 4e-12 at most (CAREX 18)
        assert abs(exc.value) <= 1e-15 * top  # ours: 2e-16 at most
        assert exc.value >= exc.threshold
        assert exc.threshold == pytest.approx(-PSD_TOL * top, rel=1e-9)
    else:
        assert eig[0] < -1e-3 * top  # CAREX 4: -5.3e-3
        assert exc.value < exc.threshold


def test_carex_11_has_no_stabilizing_solution() -> None:
    """det(sI - H) = (s^2 + 1)^2: the double pair +-i lies on the axis, as the refusal says."""
    (A, B, Q, R), exc = _refusal(11)
    H = hamiltonian(A, g_matrix(B, R), Q)
    np.testing.assert_allclose(np.poly(H), [1, 0, 2, 0, 1], atol=1e-12)
    assert exc.value <= exc.threshold and "imaginary axis" in exc.reason
    assert f"{exc.value:.1e}" in exc.reason and f"{exc.threshold:.1e}" in exc.reason


def test_carex_20_eigenvalues_not_resolved_from_the_axis() -> None:
    """Some eigenvalues' rounding bounds exceed their distance to the axis.

    Checked independently of the solver's Schur form: the eigenvalues and left and right
    eigenvectors x, y of the balanced Hamiltonian by dgeev, and for each its reciprocal
    condition number s = |y'x| / (|x| |y|). Measured: 18 of 842 have |Re| within 100 eps
    ||H||_F / s, among them the solver's eigenvalue -0.0901+224.1i (s 2e-9 there), by
    dgeev -0.0905+224.1i (s 4e-9); a real one is -0.326 by dgeev and -0.232 in the
    solver's reordered Schur form.
    """
    (A, B, Q, R), exc = _refusal(20)
    assert exc.value <= exc.threshold and "imaginary axis" in exc.reason
    H = hamiltonian(A, g_matrix(B, R), Q)
    Hb, _ = scipy.linalg.matrix_balance(H, permute=False)
    nu = np.linalg.norm(Hb)
    assert np.linalg.norm(H) > 1e5 * nu  # 8.6e11 balanced to 2.5e6
    w, vl, vr = scipy.linalg.eig(Hb, left=True, right=True)
    s = np.abs(np.sum(vl.conj() * vr, axis=0)) / (
        np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0)
    )
    unresolved = np.abs(w.real) <= IMAG_AXIS_MARGIN * EPS * nu / s
    assert np.count_nonzero(unresolved) >= 2
    # the solver's eigenvalue: the nearest by dgeev has |Re| within 20 % of the reported one
    lam = w[unresolved][np.argmin(np.abs(np.abs(w[unresolved].real) - exc.value))]
    assert abs(abs(lam.real) - exc.value) < 0.2 * exc.value


@pytest.mark.parametrize("k", [12, 14])
def test_refused_as_asymmetric_truly(k: int) -> None:
    """The Schur method cannot give X to 1e-6 here: eps x its conditioning exceeds that.

    12: ||X|| ~ 6e12, so U1 of the normalized basis [U1; U2] ~ 1/||X|| keeps eps ||X||;
    14: the closed loop has an eigenvalue with Re -5e-13, so X is determined to about
    eps ||A|| / |Re|. The refusal's asymmetry is above SYMMETRY_TOL and printed.
    """
    (A, B, Q, R), exc = _refusal(k)
    G = g_matrix(B, R)
    X = scipy_x(A, B, Q, R)
    closest = np.min(np.abs(np.linalg.eigvals(A - G @ X).real))
    loss = EPS * max(np.linalg.norm(X, 2), np.linalg.norm(A) / closest)
    assert loss > SYMMETRY_TOL  # measured 1.3e-3 (12) and 8.8e-4 (14)
    assert exc.value > exc.threshold == SYMMETRY_TOL
    assert f"{exc.value:.1e}" in exc.reason and f"{SYMMETRY_TOL:.0e}" in exc.reason


def test_carex_17_residual_truly_out_of_reach() -> None:
    """||X|| ~ 2.4e9: even scipy's X misses the relative residual 1e-9 (9.8e-8)."""
    (A, B, Q, R), exc = _refusal(17)
    X = scipy_x(A, B, Q, R)
    assert residual_of(A, g_matrix(B, R), Q, X) > 1e-9
    assert EPS * np.linalg.norm(X, 2) > 1e-9 * 100
    assert exc.value > exc.threshold == 1e-9
    assert f"{exc.value:.1e}" in exc.reason
