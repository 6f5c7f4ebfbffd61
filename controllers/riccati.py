"""The H-infinity algebraic Riccati equation of the nonlinear H-infinity controller.

We solve eq. 7.102 (DESIGN.md 3.1), the form for which the Lyapunov argument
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

Every result is checked (symmetric, small residual, positive definite, A - S P
Hurwitz) and refused with `RiccatiInfeasible` otherwise: scipy returns wrong
solutions without raising for some rho below the feasibility bound (DESIGN.md 3.3).
The stabilizing solution of an ARE is unique, so a P that passes the checks is it,
whichever way it was found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

from unimoto.models.base import FloatArray
from unimoto.models.errors import RiccatiInfeasible

Method = Literal["fast", "newton", "scipy"]

SYMMETRY_TOL = 1e-6  # relative Frobenius asymmetry a solution may have before symmetrizing
IMAG_AXIS_TOL = 1e-11  # |Re(lambda)| / (1 + ||H||_F) below which an eigenvalue counts as imaginary
NEWTON_MAX_ITER = 5  # Newton-Kleinman steps tried from a warm start before falling back to Schur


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
    Which is faster at which n was measured (DESIGN.md 3.4 sizes: n = 3 and 7).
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


def _schur(
    A: FloatArray, S: FloatArray, Q: FloatArray, rho: float
) -> tuple[FloatArray, FloatArray]:
    """P = U2 U1^-1 from the stable invariant subspace [U1; U2] of the Hamiltonian.

    H = [[A, -S], [-Q, -A']] (2n x 2n); its ordered real Schur form puts the n
    eigenvalues with Re < 0 first (LAPACK dgees, then dtrsen). Returns (P (n x n),
    real parts (n,) of those n eigenvalues).
    """
    n = A.shape[0]
    H = np.empty((2 * n, 2 * n))
    H[:n, :n] = A
    H[:n, n:] = -S
    H[n:, :n] = -Q
    H[n:, n:] = -A.T
    T, _sdim, wr, _wi, Z, _work, info = lapack.dgees(_no_select, H, compute_v=1, sort_t=0)
    if info == 0:
        # Reorder with an index array: cheaper than dgees' per-eigenvalue Python callback.
        stable = (wr < 0.0).astype(np.int32)
        _t, Z, wr, _wi, sdim, _s, _sep, info = lapack.dtrsen(
            stable, T, Z, job="N", overwrite_t=1, overwrite_q=1
        )
    if info != 0:  # dgees: QR failed; dtrsen 1: reordering failed (ill-conditioned)
        raise RiccatiInfeasible(rho, f"Schur decomposition of the Hamiltonian failed (info {info})")
    min_re = float(np.min(np.abs(wr)))
    if sdim != n or min_re <= IMAG_AXIS_TOL * (1.0 + _fro(H)):
        raise RiccatiInfeasible(
            rho,
            f"Hamiltonian has eigenvalues on the imaginary axis (min |Re| {min_re:.1e}, "
            f"{sdim} of {2 * n} counted stable)",
        )
    # P U1 = U2  <=>  U1' P' = U2'
    _lu, _piv, Pt, info = lapack.dgesv(Z[:n, :n].T, Z[n:, :n].T)
    if info != 0:
        raise RiccatiInfeasible(
            rho, "stable subspace of the Hamiltonian is not a graph (U1 singular)"
        )
    return np.asarray(Pt.T), wr[:n]


def _scipy(
    A: FloatArray, B: FloatArray, Q: FloatArray, r: float, rho: float, L: FloatArray | None
) -> FloatArray:
    """scipy's CARE with B_aug = [B L], R = diag(r/2 I_m, -rho^2 I_q) (DESIGN.md 3.3)."""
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
        raise RiccatiInfeasible(rho, f"scipy: {exc}") from None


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

    Checks, in order: symmetric, residual <= tol (also catches nan), P positive
    definite (Cholesky), A - S P Hurwitz. For the Hurwitz check:
    * closed_loop given (Schur path: the real parts (n,) of the eigenvalues of the
      invariant subspace P came from): H [I; P] = [I; P](A - SP) holds exactly when
      P solves eq. 7.102, and [I; P] spans that subspace, so eig(A - SP) are those
      eigenvalues; the residual check above makes the identity hold.
    * else the Lyapunov certificate (A - SP)'P + P(A - SP) = A'P + PA - 2 PSP < 0 with
      P > 0 (one Cholesky), and eigenvalues of A - SP only when that is inconclusive.
    """
    nP = _fro(P)
    asym = _fro(P - P.T) / nP if nP > 0.0 else 0.0
    if asym > SYMMETRY_TOL:
        raise RiccatiInfeasible(rho, f"P not symmetric (relative asymmetry {asym:.1e})")
    P = 0.5 * (P + P.T)
    lin, PSP, res = _terms(A, S, Q, P)
    if not res <= tol:
        raise RiccatiInfeasible(rho, f"residual {res:.1e} (relative) exceeds {tol:.0e}")
    if lapack.dpotrf(P)[1] != 0:
        lo = float(np.linalg.eigvalsh(P)[0])
        raise RiccatiInfeasible(rho, f"P not positive definite (min eig {lo:.2e})")
    if closed_loop is not None:
        re = float(np.max(closed_loop))
        if not re < 0.0:
            raise RiccatiInfeasible(rho, f"A - S P not Hurwitz (max Re eig {re:.2e})")
    elif lapack.dpotrf(2.0 * PSP - lin)[1] != 0:  # -(Ac'P + P Ac) > 0 proves Ac Hurwitz
        re = float(np.max(np.linalg.eigvals(A - S @ P).real))
        if not re < 0.0:
            raise RiccatiInfeasible(rho, f"A - S P not Hurwitz (max Re eig {re:.2e})")
    return P, res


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
        if P0 is None or not exc.reason.startswith("Schur decomposition"):
            raise
        P, k = _newton(A, S, Q, P0, step_tol=step_tol, max_iter=NEWTON_MAX_ITER)
        P, res = _check(A, S, Q, P, rho=rho, tol=tol)
        return AreSolution(P, res, k, "newton")
    try:
        P, res = _check(A, S, Q, P, rho=rho, tol=tol, closed_loop=closed_loop)
        return AreSolution(P, res, 0, "schur")
    except RiccatiInfeasible as exc:
        if not exc.reason.startswith("residual"):
            raise
    P, k = _newton(A, S, Q, P, step_tol=step_tol, max_iter=2)  # refine a poorly scaled Schur P
    P, res = _check(A, S, Q, P, rho=rho, tol=tol)
    return AreSolution(P, res, k, "schur+newton")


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
            math.inf, f"even LQR (rho = inf) is infeasible: {exc.reason}"
        ) from None
    if is_feasible(A, B, Q, r=r, rho=lo, L=L):
        return lo
    while not is_feasible(A, B, Q, r=r, rho=hi, L=L):
        lo, hi = hi, hi * 10.0
        if hi > 1e12:
            raise RiccatiInfeasible(hi, "no feasible rho below 1e12 although LQR is feasible")
    while hi > lo * (1.0 + rtol):
        mid = math.sqrt(lo * hi)
        if is_feasible(A, B, Q, r=r, rho=mid, L=L):
            hi = mid
        else:
            lo = mid
    return hi
