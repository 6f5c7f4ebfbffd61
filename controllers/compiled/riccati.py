"""Compiled twin of the fast path of controllers/riccati.py: eq. 7.102 by the ordered real
Schur form of the Hamiltonian, checked, Newton-refined when its residual is too large, and
the bisection for the smallest feasible rho (`min_rho`).

S = (2/r) B B' - (1/rho^2) I (L = I_n, the seed's choice; the controller uses the Python
solver for any other L). The steps, the checks and their order are those of
`riccati.solve_hinf_are(method="fast")`, and each product is taken in the form (and the
memory order) numpy takes it, through the same BLAS and scipy's own LAPACK
(models/compiled/lapack.py): the P is the Python solver's, bit for bit where the BLAS
builds agree, so a P that one accepts the other accepts.

Status codes of `solve`: OK; INFEASIBLE (a check refused the solution, or no stabilizing
solution exists); SCHUR_FAILED (LAPACK could not compute or reorder the Schur form: the
Python solver then tries Newton from the previous P, which the caller delegates to it).
"""

from __future__ import annotations

import math

import numpy as np

from unimoto.controllers import riccati as _python
from unimoto.models.base import FloatArray
from unimoto.models import lapack
from unimoto.models.compiled.jit import njit
from unimoto.models.linalg import (
    CHAR_N,
    CHAR_T,
    CHAR_V,
    alive,
    balance,
    char,
    cluster_condition,
    eig_real_max,
    fortran,
    fro,
    gesv,
    int32,
    positive_definite,
    schur,
)

OK = 0
INFEASIBLE = 1
SCHUR_FAILED = 2

# Which acceptance rules the Python solver follows (its constants are read from it): the
# per-eigenvalue imaginary-axis test with balancing, or the former |Re| threshold.
RULES_THRESHOLD = 0
RULES_BALANCED = 1
RULES = RULES_BALANCED if hasattr(_python, "_axis_test") else RULES_THRESHOLD
SYMMETRY_TOL = _python.SYMMETRY_TOL
IMAG_AXIS_TOL = getattr(_python, "IMAG_AXIS_TOL", 1e-11)
IMAG_AXIS_MARGIN = getattr(_python, "IMAG_AXIS_MARGIN", 100.0)
IMAG_AXIS_SCREEN = getattr(_python, "IMAG_AXIS_SCREEN", 1e-3)
BALANCE_GAIN = getattr(_python, "BALANCE_GAIN", 10.0)
_EPS = float(np.finfo(np.float64).eps)


@njit
def riccati_s(B: FloatArray, r: float, rho: float) -> FloatArray:
    """S = (2/r) B B' - (1/rho^2) I (n x n) of eq. 7.102 (`riccati.riccati_s`, L = I)."""
    S = (2.0 / r) * (B @ B.T)
    if rho != math.inf:
        n = S.shape[0]
        for i in range(n):
            S[i, i] -= 1.0 / (rho * rho)
    return S


@njit
def _on_axis(T: FloatArray, wr: FloatArray, wi: FloatArray, nu: float) -> bool:
    """True when an eigenvalue of T lies within rounding of the imaginary axis
    (`riccati._axis_test`): |Re| <= IMAG_AXIS_MARGIN eps nu / s, s its reciprocal
    condition number (dtrsen job "E"), tried in order of |Re| up to IMAG_AXIS_SCREEN nu."""
    N = T.shape[0]
    order = np.argsort(np.abs(wr), kind="mergesort")  # stable, as numpy's kind="stable"
    for k in order:
        re = abs(wr[k])
        if re > IMAG_AXIS_SCREEN * nu:
            break
        if wi[k] < 0.0:
            continue
        select = np.zeros(N, dtype=np.int32)
        select[k] = 1
        if wi[k] > 0.0:
            select[k + 1] = 1
        sc = cluster_condition(T, select, max(1, 2 * N))
        bound = IMAG_AXIS_MARGIN * _EPS * nu / sc if sc > 0.0 else math.inf
        if re <= bound:
            return True
    return False


@njit
def _hamiltonian_p(
    A: FloatArray, S: FloatArray, Q: FloatArray, rules: int
) -> tuple[int, FloatArray, FloatArray]:
    """(status, P, real parts (n,) of the stable eigenvalues) from the Hamiltonian
    H = [[A, -S], [-Q, -A']] (`riccati._schur`). rules RULES_BALANCED: H balanced when that
    shrinks ||H||_F more than BALANCE_GAIN, the per-eigenvalue imaginary-axis test;
    RULES_THRESHOLD: no balancing, |Re| <= IMAG_AXIS_TOL (1 + ||H||_F)."""
    n = A.shape[0]
    H = np.empty((2 * n, 2 * n))
    H[:n, :n] = A
    H[:n, n:] = -S
    H[n:, :n] = -Q
    H[n:, n:] = -A.T
    P = np.empty((n, n))
    balanced = False
    scale = np.ones(2 * n)
    nu = fro(H)
    if rules == RULES_BALANCED:
        info_b, Hb, scale_b = balance(H)
        nu_b = fro(Hb)
        if info_b == 0 and nu > BALANCE_GAIN * nu_b:
            balanced = True
            H, nu, scale = Hb, nu_b, scale_b
    info, T, Z, wr, wi, sdim = schur(H)
    if info != 0:
        return SCHUR_FAILED, P, wr[:n]
    if rules == RULES_BALANCED:
        if _on_axis(T, wr, wi, nu) or sdim != n:
            return INFEASIBLE, P, wr[:n]
    elif sdim != n or np.min(np.abs(wr)) <= IMAG_AXIS_TOL * (1.0 + nu):
        return INFEASIBLE, P, wr[:n]
    if balanced:
        for i in range(2 * n):
            for j in range(2 * n):
                Z[i, j] = scale[i] * Z[i, j]
    # P U1 = U2  <=>  U1' P' = U2'
    info, Pt = gesv(np.ascontiguousarray(Z[:n, :n].T), np.ascontiguousarray(Z[n:, :n].T))
    if info != 0:
        return INFEASIBLE, P, wr[:n]
    return OK, np.ascontiguousarray(Pt.T), wr[:n].copy()


@njit
def _terms(
    A: FloatArray, S: FloatArray, Q: FloatArray, P: FloatArray
) -> tuple[FloatArray, FloatArray, float]:
    """(A'P + PA, PSP, relative residual) of eq. 7.102 (`riccati._terms`)."""
    lin = A.T @ P
    lin = lin + lin.T
    PSP = P @ S @ P
    res = fro(lin + Q - PSP) / (fro(Q) + fro(lin) + fro(PSP))
    return lin, PSP, res


# check codes: 0 accepted, 1 residual too large, 2 refused otherwise
@njit
def check(
    A: FloatArray,
    S: FloatArray,
    Q: FloatArray,
    P: FloatArray,
    tol: float,
    closed_loop: FloatArray,
    have_closed_loop: bool,
) -> tuple[int, FloatArray]:
    """(code, symmetrized P): the checks of `riccati._check` in their order."""
    nP = fro(P)
    asym = fro(P - P.T) / nP if nP > 0.0 else 0.0
    if asym > SYMMETRY_TOL:
        return 2, P
    P = 0.5 * (P + P.T)
    lin, PSP, res = _terms(A, S, Q, P)
    if not res <= tol:
        return 1, P
    if not positive_definite(P):
        return 2, P
    if have_closed_loop:
        if not np.max(closed_loop) < 0.0:
            return 2, P
    elif not positive_definite(2.0 * PSP - lin):
        re = eig_real_max(A - S @ P)
        if not re < 0.0:
            return 2, P
    return 0, P


@njit
def lyapunov(M: FloatArray, C: FloatArray) -> FloatArray:
    """X with M'X + XM = C, symmetrized (`riccati.lyapunov`): Kronecker form for n <= 4,
    Bartels-Stewart (dgees + dtrsyl) above; nan when LAPACK fails."""
    n = M.shape[0]
    if n <= 4:
        Mt = M.T
        K = np.zeros((n * n, n * n))
        for i in range(n):
            for j in range(n):
                for k in range(n):
                    for l in range(n):
                        K[i * n + j, k * n + l] = (
                            Mt[i, k] * (1.0 if j == l else 0.0)
                            + (1.0 if i == k else 0.0) * Mt[j, l]
                        )
        info, x = gesv(K, np.ascontiguousarray(C).reshape(n * n, 1))
        X = x.reshape(n, n)
    else:
        a = fortran(M)
        wr = np.empty(n)
        wi = np.empty(n)
        vs = np.empty((n, n))
        lwork = max(3 * n, 1)
        work = np.empty(lwork)
        bwork = np.empty(n, dtype=np.int32)
        sdim = int32(0)
        inf = int32(0)
        nn = int32(n)
        jobvs, sort, lw = char(CHAR_V), char(CHAR_N), int32(lwork)
        lapack.dgees(
            jobvs.ctypes.data, sort.ctypes.data, 0, nn.ctypes.data, a.ctypes.data,
            nn.ctypes.data, sdim.ctypes.data, wr.ctypes.data, wi.ctypes.data, vs.ctypes.data,
            nn.ctypes.data, work.ctypes.data, lw.ctypes.data, bwork.ctypes.data,
            inf.ctypes.data,
        )  # fmt: skip
        alive((jobvs, sort, lw, nn, sdim, inf), (a, wr, wi, vs, work), bwork)
        info = inf[0]
        X = np.empty((n, n))
        if info == 0:
            U = vs.T  # a column-major U, as scipy's dgees returns it
            T = a  # column-major T: what dtrsyl reads
            Y = fortran(U.T @ C @ U)
            scale = np.empty(1)
            trana, tranb, isgn = char(CHAR_T), char(CHAR_N), int32(1)
            lapack.dtrsyl(
                trana.ctypes.data, tranb.ctypes.data, isgn.ctypes.data,
                nn.ctypes.data, nn.ctypes.data, T.ctypes.data, nn.ctypes.data, T.ctypes.data,
                nn.ctypes.data, Y.ctypes.data, nn.ctypes.data, scale.ctypes.data,
                inf.ctypes.data,
            )  # fmt: skip
            alive((trana, tranb, isgn, nn, inf), (T, Y, scale), nn)
            info = inf[0]
            X = U @ (Y.T / scale[0]) @ U.T
    if info != 0:
        return np.full((n, n), np.nan)
    return 0.5 * (X + X.T)


@njit
def newton(
    A: FloatArray, S: FloatArray, Q: FloatArray, P: FloatArray, step_tol: float, max_iter: int
) -> tuple[FloatArray, int]:
    """Newton-Kleinman steps on eq. 7.102 from P (`riccati._newton`)."""
    steps = 0
    while steps < max_iter:
        SP = S @ P
        P_next = lyapunov(A - SP, -(Q + P @ SP))
        step = fro(P_next - P) / fro(P_next)
        P = P_next
        steps += 1
        if not step > step_tol:
            break
    return P, steps


@njit
def solve(
    A: FloatArray, B: FloatArray, Q: FloatArray, r: float, rho: float, tol: float, rules: int
) -> tuple[int, FloatArray]:
    """(status, P) of eq. 7.102: `riccati.solve_hinf_are(method="fast")` without P0."""
    S = riccati_s(B, r, rho)
    status, P, closed_loop = _hamiltonian_p(A, S, Q, rules)
    if status != OK:
        return status, P
    code, Pc = check(A, S, Q, P, tol, closed_loop, True)
    if code == 0:
        return OK, Pc
    if code == 2:
        return INFEASIBLE, Pc
    step_tol = math.sqrt(0.1 * tol)
    P, _k = newton(A, S, Q, P, step_tol, 2)  # refine a poorly scaled Schur P
    code, Pc = check(A, S, Q, P, tol, closed_loop, False)
    return (OK if code == 0 else INFEASIBLE), Pc


@njit
def feasible(A: FloatArray, B: FloatArray, Q: FloatArray, r: float, rho: float, rules: int) -> bool:
    """`riccati.is_feasible` (L = I, tol 1e-9)."""
    return solve(A, B, Q, r, rho, 1e-9, rules)[0] == OK


@njit
def min_rho(
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    r: float,
    lo: float,
    hi: float,
    rtol: float,
    rules: int,
) -> tuple[bool, float]:
    """(found, rho): `riccati.min_rho` by the same bisection; found is False where the
    Python function raises (LQR infeasible, or no feasible rho below 1e12)."""
    if not feasible(A, B, Q, r, math.inf, rules):
        return False, math.inf
    if feasible(A, B, Q, r, lo, rules):
        return True, lo
    while not feasible(A, B, Q, r, hi, rules):
        lo, hi = hi, hi * 10.0
        if hi > 1e12:
            return False, hi
    while hi > lo * (1.0 + rtol):
        mid = math.sqrt(lo * hi)
        if feasible(A, B, Q, r, mid, rules):
            hi = mid
        else:
            lo = mid
    return True, hi


def solve_are(
    A: FloatArray, B: FloatArray, Q: FloatArray, *, r: float, rho: float, tol: float = 1e-9
) -> tuple[int, FloatArray]:
    """(status, P (n x n)) for float arrays A (n x n), B (n x m), Q (n x n); see `solve`."""
    return solve(  # type: ignore[no-any-return]
        np.ascontiguousarray(A, dtype=np.float64),
        np.ascontiguousarray(B, dtype=np.float64),
        np.ascontiguousarray(Q, dtype=np.float64),
        float(r),
        float(rho),
        float(tol),
        RULES,
    )
