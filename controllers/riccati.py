"""The H-infinity algebraic Riccati equation of the nonlinear H-infinity controller.

We solve eq. 7.102 (docs/mathematics.md), the form for which the Lyapunov argument
(eqs. 7.104-7.111) closes with u = -(1/r) B'P e:

    A'P + PA + Q - P S P = 0,   S = (2/r) B B' - (1/rho^2) L L'          (7.102)

It is the standard H-infinity state-feedback ARE with control weight r/2 and
attenuation rho; rho = inf gives the LQR ARE with control weight r/2. The seed's
eq. 7.19 / 7.26 / 7.94 form, P((1/r) BB' - (1/(2 rho^2)) LL')P, is the same
equation with r -> 2r and rho -> sqrt(2) rho (`from_eq_7_19`).

Solvers (`method`):

* "fast": the ordered real Schur form of the 2n x 2n Hamiltonian, straight through
  LAPACK's dgees (numpy/scipy wrapper overhead dominates at n = 3), Newton-refined
  when its residual is too large.
* "newton": Newton-Kleinman steps warm-started from P0 (the previous control step's
  P), then "fast" when they do not give a checked solution. Measured here it is no
  faster than "fast": three steps (needed for 1e-9) cost three Lyapunov solves, more
  than one 2n x 2n Schur form at n = 3 and 7 (see harness/bench.py).
* "scipy": `scipy.linalg.solve_continuous_are` with B_aug = [B L] and
  R = diag(r/2 I, -rho^2 I), the side-by-side baseline.

Every result is checked (symmetric, small residual, A - S P Hurwitz, positive definite)
and refused with `RiccatiInfeasible` otherwise: scipy returns wrong solutions without
raising for some rho below the feasibility bound (docs/mathematics.md). The stabilizing
solution of an ARE is unique, so a P that passes the checks is it, whichever way it was
found. A refusal names the check that failed (`RiccatiInfeasible.check`, a
`RiccatiCheck`) and the quantity and threshold it compared; the fallbacks below read
that field, never the text.

`solve_are` is the same solver for any A'P + PA + Q - P S P = 0 with symmetric S (a plain
CARE has S = B R^-1 B'); `solve_hinf_are` builds S of eq. 7.102 and calls it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

from unimoto.models.base import FloatArray
from unimoto.models.errors import RiccatiCheck, RiccatiInfeasible

Method = Literal["fast", "newton", "scipy"]

SYMMETRY_TOL = 1e-6  # relative Frobenius asymmetry a solution may have before symmetrizing
NEWTON_MAX_ITER = 5  # Newton-Kleinman steps tried from a warm start before falling back to Schur
# The imaginary-axis test (`_axis_test`): an eigenvalue counts as on the axis when |Re| is
# within IMAG_AXIS_MARGIN times its first-order rounding bound eps ||H||_F / s.
IMAG_AXIS_MARGIN = 100.0
# Only eigenvalues with |Re| <= IMAG_AXIS_SCREEN ||H||_F get that test (it costs a dtrsen);
# rounding moves an eigenvalue of a defective cluster of order k on the axis by about
# eps^(1/k) ||H||, below 1e-3 ||H|| up to k = 4.
IMAG_AXIS_SCREEN = 1e-3
# The Hamiltonian is balanced (LAPACK dgebal) before its Schur form when that shrinks
# ||H||_F more than this factor: less saves under one digit of rounding, and a well-scaled
# problem keeps the unbalanced arithmetic, bit for bit.
BALANCE_GAIN = 10.0
# A stabilizing P whose most negative eigenvalue is within PSD_TOL of its largest
# eigenvalue's size is semidefinite (that eigenvalue is zero within the accuracy the
# symmetry check lets through), not indefinite. On the CAREX collection the semidefinite
# solutions have min eigenvalue >= -2e-16 relative, the indefinite CAREX 4 has -5.3e-3.
PSD_TOL = SYMMETRY_TOL
# The former imaginary-axis test, |Re| <= IMAG_AXIS_TOL (1 + ||H||_F) with the unbalanced
# ||H||_F, which a badly scaled but well-posed problem inflates (CAREX 13 and 20 have
# ||H||_F ~ 1e12). No longer used here; controllers/compiled/riccati.py still reads it.
IMAG_AXIS_TOL = 1e-11
_EPS = float(np.finfo(np.float64).eps)


@dataclass(frozen=True)
class AreSolution:
    """A checked stabilizing solution of eq. 7.102.

    P: (n x n) symmetric positive definite solution.
    residual: ||A'P + PA + Q - PSP||_F / (||Q||_F + ||A'P + PA||_F + ||PSP||_F).
    iterations: Newton-Kleinman steps taken (0 for a plain Schur or scipy solve).
    method: "newton" (warm start), "schur", "schur+newton" (Schur refined) or "scipy".
    """

    P: FloatArray
    residual: float
    iterations: int
    method: str


def from_eq_7_19(r: float, rho: float) -> tuple[float, float]:
    """(r, rho) of eq. 7.102 that give the same equation as eq. 7.19 with (r, rho).

    Eq. 7.19 has P((1/r) BB' - (1/(2 rho^2)) LL')P; 7.102 has P((2/r') BB' - (1/rho'^2) LL')P,
    so r' = 2 r and rho' = sqrt(2) rho.
    """
    return 2.0 * r, math.sqrt(2.0) * rho


def riccati_s(B: FloatArray, *, r: float, rho: float, L: FloatArray | None = None) -> FloatArray:
    """S = (2/r) B B' - (1/rho^2) L L' (n x n) of eq. 7.102; L = None is the identity."""
    S = (2.0 / r) * (B @ B.T)
    if rho != math.inf:
        if L is None:
            S.flat[:: S.shape[0] + 1] -= 1.0 / (rho * rho)
        else:
            S -= (L @ L.T) / (rho * rho)
    return S


def _fro(X: FloatArray) -> float:
    return math.sqrt(float(np.vdot(X, X)))


def _matrix(name: str, X: object, rows: int | None, cols: int | None) -> FloatArray:
    """X as a float64 matrix with the given rows/cols (None: any); ValueError naming `name`."""
    a = np.asarray(X, dtype=np.float64)
    if (
        a.ndim != 2
        or (rows is not None and a.shape[0] != rows)
        or (cols is not None and a.shape[1] != cols)
    ):
        want = f"{'?' if rows is None else rows} x {'?' if cols is None else cols}"
        raise ValueError(f"{name} must be a {want} matrix, got shape {a.shape}")
    return a


def _terms(
    A: FloatArray, S: FloatArray, Q: FloatArray, P: FloatArray
) -> tuple[FloatArray, FloatArray, float]:
    """(A'P + PA, PSP, relative residual) of eq. 7.102 at a symmetric P."""
    lin = A.T @ P
    lin = lin + lin.T
    PSP = P @ S @ P
    res = _fro(lin + Q - PSP) / (_fro(Q) + _fro(lin) + _fro(PSP))
    return lin, PSP, res


def residual_of(A: FloatArray, S: FloatArray, Q: FloatArray, P: FloatArray) -> float:
    """||A'P + PA + Q - PSP||_F / (||Q||_F + ||A'P + PA||_F + ||PSP||_F) at a symmetric P."""
    return _terms(A, S, Q, P)[2]


def _no_select(wr: float, wi: float) -> int:
    return 0


def lyapunov(M: FloatArray, C: FloatArray) -> FloatArray:
    """X (n x n) with M'X + XM = C (C symmetric), symmetrized.

    n <= 4: the Kronecker form, one (n^2 x n^2) LU. Row-major vec:
    (M'X + XM)_ij = sum_k M_ki X_kj + sum_l X_il M_lj, so K[(i, j), (k, l)] = M_ki d_jl + d_ik M_lj.
    n > 4: Bartels-Stewart, M = U T U' (real Schur), T'Y + YT = U'CU (LAPACK dtrsyl), X = U Y U'.
    Which is faster at which n was measured (the model sizes: n = 3 and 7).
    """
    n = M.shape[0]
    if n <= 4:
        Mt = M.T
        eye = np.eye(n)
        K = (
            Mt[:, None, :, None] * eye[None, :, None, :]
            + eye[:, None, :, None] * Mt[None, :, None, :]
        )
        _lu, _piv, x, info = lapack.dgesv(K.reshape(n * n, n * n), C.reshape(n * n))
        X = x.reshape(n, n)
    else:
        T, _sdim, _wr, _wi, U, _work, info = lapack.dgees(_no_select, M, compute_v=1, sort_t=0)
        if info == 0:
            Y, scale, info = lapack.dtrsyl(T, T, U.T @ C @ U, trana="T", tranb="N", isgn=1)
            X = U @ (Y / scale) @ U.T
    if info != 0:
        return np.full((n, n), np.nan)
    return 0.5 * (X + X.T)


def _newton(
    A: FloatArray, S: FloatArray, Q: FloatArray, P: FloatArray, *, step_tol: float, max_iter: int
) -> tuple[FloatArray, int]:
    """Newton-Kleinman steps on eq. 7.102 from P; returns (P, steps).

    Step: with Ac = A - S P_k, solve Ac' P_{k+1} + P_{k+1} Ac = -(Q + P_k S P_k).
    Convergence is quadratic near the solution, so the error of P_{k+1} is about the
    square of the step ||P_{k+1} - P_k|| / ||P_{k+1}||: stop when the step is below
    step_tol or after max_iter steps (nan when a Lyapunov solve fails). The caller checks.
    """
    steps = 0
    while steps < max_iter:
        SP = S @ P
        P_next = lyapunov(A - SP, -(Q + P @ SP))
        step = _fro(P_next - P) / _fro(P_next)
        P = P_next
        steps += 1
        if not step > step_tol:  # also stops on nan
            break
    return P, steps


def _axis_test(
    T: FloatArray, wr: FloatArray, wi: FloatArray, nu: float
) -> tuple[complex, float, float, float] | None:
    """An eigenvalue of the quasi-triangular T within rounding of the imaginary axis.

    Returns (lambda, |Re lambda|, bound, s) for the first eigenvalue (or conjugate pair),
    in order of |Re|, with |Re| <= bound, or None when every eigenvalue is off the axis.

    What is numerically right: the Schur form is backward stable, so its eigenvalues are
    exact for H + E with ||E|| ~ eps ||H||_F, and to first order an eigenvalue (for a
    conjugate pair, their mean, which is Re lambda) moves by at most ||E|| / s, s the
    reciprocal condition number of that eigenvalue or pair (LAPACK Users' Guide, Sect. 4.8;
    dtrsen job "E"). |Re lambda| above that bound proves lambda off the axis; at or below
    it, it may lie on it. A threshold on ||H||_F alone (the former test) refuses the badly
    scaled but well-posed CAREX 13 and 20 and accepts the double pair +-i of CAREX 11, whose
    rounding splits it by sqrt(eps). The bound is taken times IMAG_AXIS_MARGIN for the
    dimension factor of ||E|| and the second-order term. nu = ||H||_F of the matrix whose
    Schur form T is (the balanced one where it was balanced).
    """
    N = T.shape[0]
    order = np.argsort(np.abs(wr), kind="stable")
    for k in order:
        re = abs(float(wr[k]))
        if re > IMAG_AXIS_SCREEN * nu:
            break
        if wi[k] < 0.0:  # the second of a pair: tested with the first
            continue
        select = np.zeros(N, dtype=np.int32)
        select[k] = 1
        if wi[k] > 0.0:
            select[k + 1] = 1
        s = float(lapack.dtrsen(select, T, T, job="E", wantq=0, lwork=max(1, 2 * N))[5])
        bound = IMAG_AXIS_MARGIN * _EPS * nu / s if s > 0.0 else math.inf
        if re <= bound:
            return complex(float(wr[k]), float(wi[k])), re, bound, s
    return None


def _schur(
    A: FloatArray, S: FloatArray, Q: FloatArray, rho: float
) -> tuple[FloatArray, FloatArray]:
    """P = U2 U1^-1 from the stable invariant subspace [U1; U2] of the Hamiltonian.

    H = [[A, -S], [-Q, -A']] (2n x 2n); its ordered real Schur form puts the n
    eigenvalues with Re < 0 first (LAPACK dgees, then dtrsen). H is first balanced,
    Hb = D^-1 H D with D diagonal (dgebal, powers of 2), when that shrinks ||H||_F more
    than BALANCE_GAIN; the subspace of H is then D times that of Hb. Returns (P (n x n),
    real parts (n,) of those n eigenvalues).
    """
    n = A.shape[0]
    H = np.empty((2 * n, 2 * n))
    H[:n, :n] = A
    H[:n, n:] = -S
    H[n:, :n] = -Q
    H[n:, n:] = -A.T
    nu = _fro(H)
    Hb, _lo, _hi, scale, info = lapack.dgebal(H, scale=1, permute=0)
    nu_b = _fro(Hb)
    balanced = info == 0 and nu > BALANCE_GAIN * nu_b
    if balanced:
        H, nu = Hb, nu_b
    routine = "dgees"
    T, _sdim, wr, wi, Z, _work, info = lapack.dgees(_no_select, H, compute_v=1, sort_t=0)
    if info == 0:
        # Reorder with an index array: cheaper than dgees' per-eigenvalue Python callback.
        routine = "dtrsen"
        stable = (wr < 0.0).astype(np.int32)
        T, Z, wr, wi, sdim, _s, _sep, info = lapack.dtrsen(
            stable, T, Z, job="N", overwrite_t=1, overwrite_q=1
        )
    if info != 0:  # dgees: QR failed; dtrsen 1: reordering failed (ill-conditioned)
        raise RiccatiInfeasible(
            rho,
            f"Schur decomposition of the Hamiltonian failed: LAPACK {routine} info {info} (!= 0)",
            check=RiccatiCheck.SCHUR,
            value=float(info),
            threshold=0.0,
        )
    on_axis = _axis_test(T, wr, wi, nu)
    if on_axis is not None:
        lam, re, bound, s = on_axis
        raise RiccatiInfeasible(
            rho,
            f"Hamiltonian eigenvalue {lam.real:.3e}{lam.imag:+.3e}i is within rounding of "
            f"the imaginary axis: |Re| {re:.1e} <= {bound:.1e} = {IMAG_AXIS_MARGIN:g} eps "
            f"||H||_F / s (||H||_F {nu:.1e}{' balanced' if balanced else ''}, "
            f"condition s {s:.1e}), so no stabilizing solution can be told apart",
            check=RiccatiCheck.IMAGINARY_AXIS,
            value=re,
            threshold=bound,
        )
    if sdim != n:
        raise RiccatiInfeasible(
            rho,
            f"{sdim} of the {2 * n} Hamiltonian eigenvalues counted stable, not n = {n}",
            check=RiccatiCheck.STABLE_COUNT,
            value=float(sdim),
            threshold=float(n),
        )
    if balanced:
        Z = scale[:, None] * Z
    # P U1 = U2  <=>  U1' P' = U2'
    _lu, _piv, Pt, info = lapack.dgesv(Z[:n, :n].T, Z[n:, :n].T)
    if info != 0:
        raise RiccatiInfeasible(
            rho,
            f"stable subspace of the Hamiltonian is not a graph: U1 is singular "
            f"(LU pivot {info} of {n} is exactly 0)",
            check=RiccatiCheck.NOT_GRAPH,
            value=0.0,
            threshold=0.0,
        )
    return np.asarray(Pt.T), wr[:n]


def _scipy(
    A: FloatArray, B: FloatArray, Q: FloatArray, r: float, rho: float, L: FloatArray | None
) -> FloatArray:
    """scipy's CARE with B_aug = [B L], R = diag(r/2 I_m, -rho^2 I_q) (docs/mathematics.md)."""
    m = B.shape[1]
    if rho != math.inf:
        Lm = np.eye(A.shape[0]) if L is None else L
        Baug = np.hstack([B, Lm])
        R = np.diag(np.r_[np.full(m, 0.5 * r), np.full(Lm.shape[1], -rho * rho)])
    else:
        Baug, R = B, 0.5 * r * np.eye(m)
    try:
        return np.asarray(scipy.linalg.solve_continuous_are(A, Baug, Q, R))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RiccatiInfeasible(rho, f"scipy: {exc}", check=RiccatiCheck.SCIPY) from None


def _check(
    A: FloatArray,
    S: FloatArray,
    Q: FloatArray,
    P: FloatArray,
    *,
    rho: float,
    tol: float,
    closed_loop: FloatArray | None = None,
) -> tuple[FloatArray, float]:
    """Check a candidate; returns (symmetrized P, relative residual) or raises.

    Checks, in order: symmetric, residual <= tol (also catches nan), A - S P Hurwitz
    (the candidate is the stabilizing solution), P positive definite (Cholesky; a
    stabilizing P that fails it is named semidefinite or indefinite). For the Hurwitz check:
    * closed_loop given (Schur path: the real parts (n,) of the eigenvalues of the
      invariant subspace P came from): H [I; P] = [I; P](A - SP) holds exactly when
      P solves eq. 7.102, and [I; P] spans that subspace, so eig(A - SP) are those
      eigenvalues; the residual check above makes the identity hold.
    * else, with P > 0, the Lyapunov certificate (A - SP)'P + P(A - SP) = A'P + PA - 2 PSP
      < 0 (one Cholesky), and eigenvalues of A - SP only when that is inconclusive or P is
      not positive definite.
    """
    nP = _fro(P)
    asym = _fro(P - P.T) / nP if nP > 0.0 else 0.0
    if asym > SYMMETRY_TOL:
        # The symmetric part is the nearest symmetric matrix, so P is at least asym / 2
        # (relative) from the solution, which is symmetric.
        raise RiccatiInfeasible(
            rho,
            f"P not symmetric: relative asymmetry {asym:.1e} > {SYMMETRY_TOL:.0e} "
            f"(so P is at least {asym / 2:.1e}, relative, from the solution)",
            check=RiccatiCheck.SYMMETRY,
            value=asym,
            threshold=SYMMETRY_TOL,
        )
    P = 0.5 * (P + P.T)
    lin, PSP, res = _terms(A, S, Q, P)
    if not res <= tol:
        raise RiccatiInfeasible(
            rho,
            f"residual {res:.1e} (relative) exceeds {tol:.0e}",
            check=RiccatiCheck.RESIDUAL,
            value=res,
            threshold=tol,
        )
    definite = lapack.dpotrf(P)[1] == 0
    re = -math.inf
    if closed_loop is not None:
        re = float(np.max(closed_loop))
    elif not definite or lapack.dpotrf(2.0 * PSP - lin)[1] != 0:
        # -(Ac'P + P Ac) > 0 with P > 0 proves Ac Hurwitz; otherwise the eigenvalues decide
        re = float(np.max(np.linalg.eigvals(A - S @ P).real))
    if not re < 0.0:
        raise RiccatiInfeasible(
            rho,
            f"A - S P not Hurwitz: max Re eig {re:.2e} >= 0 (P is not the stabilizing solution)",
            check=RiccatiCheck.NOT_HURWITZ,
            value=re,
            threshold=0.0,
        )
    if not definite:
        eig = np.linalg.eigvalsh(P)
        lo, top = float(eig[0]), float(np.max(np.abs(eig)))
        if lo >= -PSD_TOL * top:
            raise RiccatiInfeasible(
                rho,
                f"a stabilizing solution exists but is only semidefinite (min eigenvalue "
                f"{lo:.2e} >= -{PSD_TOL:.0e} x its largest {top:.2e}), and the H-infinity "
                f"use needs P > 0",
                check=RiccatiCheck.SEMIDEFINITE,
                value=lo,
                threshold=-PSD_TOL * top,
            )
        raise RiccatiInfeasible(
            rho,
            f"the stabilizing solution is indefinite (min eigenvalue {lo:.2e} < -{PSD_TOL:.0e} "
            f"x its largest {top:.2e}), and the H-infinity use needs P > 0",
            check=RiccatiCheck.INDEFINITE,
            value=lo,
            threshold=-PSD_TOL * top,
        )
    return P, res


def _solve(
    A: FloatArray,
    S: FloatArray,
    Q: FloatArray,
    *,
    rho: float,
    P0: FloatArray | None,
    method: Literal["fast", "newton"],
    tol: float,
) -> AreSolution:
    """The checked stabilizing solution of A'P + PA + Q - P S P = 0; arguments validated.

    rho: the attenuation S was built with (math.inf for none), for the refusals only.
    """
    step_tol = math.sqrt(0.1 * tol)  # Newton: error after a step ~ (step size)^2
    if method == "newton" and P0 is not None:
        P, k = _newton(A, S, Q, P0, step_tol=step_tol, max_iter=NEWTON_MAX_ITER)
        try:
            P, res = _check(A, S, Q, P, rho=rho, tol=tol)
            return AreSolution(P, res, k, "newton")
        except RiccatiInfeasible:
            pass  # not converged, or converged to a non-stabilizing P: the Schur form decides
    try:
        P, closed_loop = _schur(A, S, Q, rho)
    except RiccatiInfeasible as exc:
        if P0 is None or exc.check is not RiccatiCheck.SCHUR:
            raise
        P, k = _newton(A, S, Q, P0, step_tol=step_tol, max_iter=NEWTON_MAX_ITER)
        P, res = _check(A, S, Q, P, rho=rho, tol=tol)
        return AreSolution(P, res, k, "newton")
    try:
        P, res = _check(A, S, Q, P, rho=rho, tol=tol, closed_loop=closed_loop)
        return AreSolution(P, res, 0, "schur")
    except RiccatiInfeasible as exc:
        if exc.check is not RiccatiCheck.RESIDUAL:
            raise
    P, k = _newton(A, S, Q, P, step_tol=step_tol, max_iter=2)  # refine a poorly scaled Schur P
    P, res = _check(A, S, Q, P, rho=rho, tol=tol)
    return AreSolution(P, res, k, "schur+newton")


def solve_are(
    A: FloatArray,
    S: FloatArray,
    Q: FloatArray,
    *,
    P0: FloatArray | None = None,
    method: Literal["fast", "newton"] = "fast",
    tol: float = 1e-9,
) -> AreSolution:
    """The stabilizing solution P of A'P + PA + Q - P S P = 0, checked.

    A: (n x n); S: (n x n) symmetric, B R^-1 B' for the CARE A'P + PA + Q - P B R^-1 B' P = 0
    and (2/r) BB' - (1/rho^2) LL' for eq. 7.102; Q: (n x n) symmetric. method, P0 and tol
    as in `solve_hinf_are`. The refusals (RiccatiInfeasible) carry rho = inf.
    """
    A = _matrix("A", A, None, None)
    n = A.shape[0]
    if A.shape[1] != n:
        raise ValueError(f"A must be square, got shape {A.shape}")
    S = _matrix("S", S, n, n)
    Q = _matrix("Q", Q, n, n)
    if method not in ("fast", "newton"):
        raise ValueError(f"method must be 'fast' or 'newton', got {method!r}")
    if P0 is not None:
        P0 = _matrix("P0", P0, n, n)
    return _solve(A, S, Q, rho=math.inf, P0=P0, method=method, tol=tol)


def solve_hinf_are(
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    *,
    r: float,
    rho: float,
    L: FloatArray | None = None,
    P0: FloatArray | None = None,
    method: Method = "fast",
    tol: float = 1e-9,
) -> AreSolution:
    """The stabilizing solution P of eq. 7.102, checked.

    A: (n x n) df/dx at the operating point (eq. 7.12); B: (n x m) df/du (eq. 7.13);
    Q: (n x n) symmetric positive definite state weight; L: (n x q) disturbance input
    (None: I_n); r > 0 control weight; rho > 0 attenuation (math.inf: LQR with weight r/2).
    method: "fast" (ordered Schur; Newton-refined when its residual is too large; Newton
    from P0 when LAPACK cannot reorder the Schur form), "newton" (Newton-Kleinman from P0
    first, then "fast") or "scipy".
    P0: (n x n) warm start, the previous step's P.
    tol: bound on the relative residual (`AreSolution.residual`).

    Raises ValueError (naming the argument) on bad shapes or values and
    RiccatiInfeasible when no checked stabilizing solution is found.
    """
    A = _matrix("A", A, None, None)
    n = A.shape[0]
    if A.shape[1] != n:
        raise ValueError(f"A must be square, got shape {A.shape}")
    B = _matrix("B", B, n, None)
    Q = _matrix("Q", Q, n, n)
    if L is not None:
        L = _matrix("L", L, n, None)
    if not r > 0.0:
        raise ValueError(f"r must be > 0, got {r}")
    if not rho > 0.0:
        raise ValueError(f"rho must be > 0, got {rho}")
    S = riccati_s(B, r=r, rho=rho, L=L)

    if method == "scipy":
        P, res = _check(A, S, Q, _scipy(A, B, Q, r, rho, L), rho=rho, tol=tol)
        return AreSolution(P, res, 0, "scipy")
    if method not in ("fast", "newton"):
        raise ValueError(f"method must be 'fast', 'newton' or 'scipy', got {method!r}")
    if P0 is not None:
        P0 = _matrix("P0", P0, n, n)
    return _solve(A, S, Q, rho=rho, P0=P0, method=method, tol=tol)


def is_feasible(
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    *,
    r: float,
    rho: float,
    L: FloatArray | None = None,
) -> bool:
    """True when eq. 7.102 has a checked stabilizing solution at this rho."""
    try:
        solve_hinf_are(A, B, Q, r=r, rho=rho, L=L)
    except RiccatiInfeasible:
        return False
    return True


def min_rho(
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    *,
    r: float,
    L: FloatArray | None = None,
    lo: float = 1e-3,
    hi: float = 1e3,
    rtol: float = 1e-3,
) -> float:
    """The smallest feasible rho of eq. 7.102 at this operating point (end of Sect. 7.2.6).

    Bisection in log(rho) on [lo, hi]: the feasible set is [rho*, inf) (rho* the
    H-infinity bound), so the result h satisfies rho* in [h / (1 + rtol), h] and h
    is feasible. Returns lo when lo is already feasible. hi grows (x10, up to 1e12)
    while infeasible. Raises RiccatiInfeasible when even rho = inf (LQR) has no
    stabilizing solution, e.g. (A, B) not stabilizable (the unicycle at v = 0).
    """
    if not 0.0 < lo < hi:
        raise ValueError(f"need 0 < lo < hi, got lo={lo}, hi={hi}")
    if not rtol > 0.0:
        raise ValueError(f"rtol must be > 0, got {rtol}")
    try:
        solve_hinf_are(A, B, Q, r=r, rho=math.inf, L=L)
    except RiccatiInfeasible as exc:
        raise RiccatiInfeasible(
            math.inf,
            f"even LQR (rho = inf) is infeasible: {exc.reason}",
            check=exc.check,
            value=exc.value,
            threshold=exc.threshold,
        ) from None
    if is_feasible(A, B, Q, r=r, rho=lo, L=L):
        return lo
    while not is_feasible(A, B, Q, r=r, rho=hi, L=L):
        lo, hi = hi, hi * 10.0
        if hi > 1e12:
            raise RiccatiInfeasible(
                hi,
                f"no feasible rho up to {lo:g}, the search's ceiling 1e12, although LQR is "
                f"feasible",
                check=RiccatiCheck.NO_FEASIBLE_RHO,
                value=lo,
                threshold=1e12,
            )
    while hi > lo * (1.0 + rtol):
        mid = math.sqrt(lo * hi)
        if is_feasible(A, B, Q, r=r, rho=mid, L=L):
            hi = mid
        else:
            lo = mid
    return hi
