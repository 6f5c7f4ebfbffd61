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
  LAPACK's dgees and dtrsen (models/linalg.py), Newton-refined when its residual is too
  large; Newton from P0 when LAPACK cannot compute or reorder the Schur form.
* "newton": Newton-Kleinman steps warm-started from P0 (the previous control step's
  P), then "fast" when they do not give a checked solution. Measured here it is no
  faster than "fast": three steps (needed for 1e-9) cost three Lyapunov solves, more
  than one 2n x 2n Schur form at n = 3 and 7 (see harness/bench).
* "scipy": `scipy.linalg.solve_continuous_are` with B_aug = [B L] and
  R = diag(r/2 I, -rho^2 I), the side-by-side baseline (Python only), checked by the
  same check kernel.

Every result is checked (symmetric, small residual, A - S P Hurwitz, positive definite)
and refused otherwise: scipy returns wrong solutions without raising for some rho below
the feasibility bound (docs/mathematics.md). The stabilizing solution of an ARE is
unique, so a P that passes the checks is it, whichever way it was found.

One source: the solver is written once, as kernels (models/kernel.py) that run as
written (the interpreted backend) or compiled into an entry (`SOLVE`, `CHECK`,
`MIN_RHO`; the H-infinity controller's step compiles them into its own). A kernel
returns a check code (OK, SCHUR, IMAGINARY_AXIS, ...) and a small array of the figures
the refusal's message needs (`fig[VALUE]`, `fig[THRESHOLD]`, then the check's own, see
`_REASONS`); `refusal` turns them into the `RiccatiInfeasible` the Python API raises
(its `check`, `value`, `threshold` and text). Decisions read the code, never the text.

`solve_are` is the same solver for any A'P + PA + Q - P S P = 0 with symmetric S (a plain
CARE has S = B R^-1 B'); `solve_hinf_are` builds S of eq. 7.102 and calls it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg

from unimoto.models import lapack
from unimoto.models.base import FloatArray
from unimoto.models.errors import RiccatiCheck, RiccatiInfeasible
from unimoto.models.kernel import Backend, Entry, kernel
from unimoto.models.linalg import (
    CHAR_N,
    CHAR_T,
    alive,
    balance,
    char,
    cluster_condition,
    eig_real_max,
    eigvalsh,
    fortran,
    fro,
    gesv,
    int32,
    positive_definite,
    real_schur,
    schur,
)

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
# The relative residual a solution must reach (`AreSolution.residual`), by default.
TOL = 1e-9
_EPS = float(np.finfo(np.float64).eps)

# Check codes: what a kernel returns (OK, or the check that refused).
OK = 0
SCHUR = 1  # LAPACK could not compute or reorder the Hamiltonian's Schur form
IMAGINARY_AXIS = 2  # an eigenvalue within rounding of the imaginary axis
STABLE_COUNT = 3  # not n of the 2n eigenvalues counted stable
NOT_GRAPH = 4  # U1 of the stable subspace [U1; U2] is singular
SYMMETRY = 5  # the candidate P is not symmetric
RESIDUAL = 6  # the candidate's relative residual exceeds the tolerance
NOT_HURWITZ = 7  # A - S P is not Hurwitz
SEMIDEFINITE = 8  # the stabilizing solution is singular (P >= 0, not P > 0)
INDEFINITE = 9  # the stabilizing solution has a negative eigenvalue
NO_FEASIBLE_RHO = 10  # min_rho found no feasible rho below its ceiling

# The figures of a refusal (`fig`, N_FIG floats): the quantity the check compared and its
# bound, then the check's own (EXTRA, EXTRA + 1, ...; `_REASONS` says which).
VALUE, THRESHOLD, EXTRA = 0, 1, 2
N_FIG = 7

# Solver methods of the kernels.
FAST = 0
NEWTON = 1
METHODS = {"fast": FAST, "newton": NEWTON}

# How a solution was found (`AreSolution.method`), by code.
BY_NEWTON, BY_SCHUR, BY_SCHUR_NEWTON = 0, 1, 2
HOW = ("newton", "schur", "schur+newton")

# The routine that failed, for SCHUR refusals (fig[EXTRA]).
DGEES, DTRSEN = 0, 1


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


# ------------------------------------------------------------------ the kernels


@kernel
def _figures(code: int, value: float, threshold: float) -> FloatArray:
    """The figure array of a refusal (nan in the check's own slots)."""
    fig = np.full(N_FIG, np.nan)
    fig[VALUE] = value
    fig[THRESHOLD] = threshold
    return fig


@kernel
def hinf_s(B: FloatArray, r: float, rho: float, L: FloatArray, identity_L: bool) -> FloatArray:
    """S = (2/r) B B' - (1/rho^2) L L' (n x n) of eq. 7.102; identity_L: L = I_n (L unread)."""
    S = (2.0 / r) * (B @ B.T)
    if rho != math.inf:
        if identity_L:
            n = S.shape[0]
            for i in range(n):
                S[i, i] -= 1.0 / (rho * rho)
        else:
            S = S - (L @ L.T) / (rho * rho)
    return S


@kernel
def terms(
    A: FloatArray, S: FloatArray, Q: FloatArray, P: FloatArray
) -> tuple[FloatArray, FloatArray, float]:
    """(A'P + PA, PSP, relative residual) of eq. 7.102 at a symmetric P."""
    lin = A.T @ P
    lin = lin + lin.T
    PSP = P @ S @ P
    res = fro(lin + Q - PSP) / (fro(Q) + fro(lin) + fro(PSP))
    return lin, PSP, res


@kernel
def lyapunov_kernel(M: FloatArray, C: FloatArray) -> FloatArray:
    """X (n x n) with M'X + XM = C (C symmetric), symmetrized; nan where LAPACK fails.

    n <= 4: the Kronecker form, one (n^2 x n^2) LU. Row-major vec:
    (M'X + XM)_ij = sum_k M_ki X_kj + sum_l X_il M_lj, so K[(i, j), (k, l)] = M_ki d_jl + d_ik M_lj.
    n > 4: Bartels-Stewart, M = U T U' (real Schur, dgees), T'Y + YT = U'CU (dtrsyl),
    X = U Y U'. Which is faster at which n was measured (the model sizes: n = 3 and 7).
    """
    n = M.shape[0]
    if n <= 4:
        Mt = M.T
        K = np.zeros((n * n, n * n))
        for i in range(n):
            for j in range(n):
                for k in range(n):
                    for l in range(n):  # noqa: E741
                        K[i * n + j, k * n + l] = (
                            Mt[i, k] * (1.0 if j == l else 0.0)
                            + (1.0 if i == k else 0.0) * Mt[j, l]
                        )
        info, x = gesv(K, np.ascontiguousarray(C).reshape(n * n, 1))
        X = x.reshape(n, n)
    else:
        info, a, vs, _wr, _wi = real_schur(M)
        nn = int32(n)
        inf = int32(0)
        X = np.empty((n, n))
        if info == 0:
            U = vs.T  # the column-major U, as scipy's dgees returns it
            T = a  # the column-major T: what dtrsyl reads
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


@kernel
def newton(
    A: FloatArray, S: FloatArray, Q: FloatArray, P: FloatArray, step_tol: float, max_iter: int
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
        P_next = lyapunov_kernel(A - SP, -(Q + P @ SP))
        step = fro(P_next - P) / fro(P_next)
        P = P_next
        steps += 1
        if not step > step_tol:  # also stops on nan
            break
    return P, steps


@kernel
def _axis_test(
    T: FloatArray, wr: FloatArray, wi: FloatArray, nu: float
) -> tuple[bool, float, float, float, float, float]:
    """An eigenvalue of the quasi-triangular T within rounding of the imaginary axis.

    Returns (found, |Re lambda|, bound, s, Re lambda, Im lambda) for the first eigenvalue
    (or conjugate pair), in order of |Re|, with |Re| <= bound (found False when every
    eigenvalue is off the axis).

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
    order = np.argsort(np.abs(wr), kind="mergesort")  # stable, as numpy's kind="stable"
    for k in order:
        re = abs(wr[k])
        if re > IMAG_AXIS_SCREEN * nu:
            break
        if wi[k] < 0.0:  # the second of a pair: tested with the first
            continue
        select = np.zeros(N, dtype=np.int32)
        select[k] = 1
        if wi[k] > 0.0:
            select[k + 1] = 1
        s = cluster_condition(T, select, max(1, 2 * N))
        bound = IMAG_AXIS_MARGIN * _EPS * nu / s if s > 0.0 else math.inf
        if re <= bound:
            return True, re, bound, s, wr[k], wi[k]
    return False, 0.0, 0.0, 0.0, 0.0, 0.0


@kernel
def hamiltonian_p(
    A: FloatArray, S: FloatArray, Q: FloatArray
) -> tuple[int, FloatArray, FloatArray, FloatArray]:
    """(code, P, real parts (n,) of the stable eigenvalues, figures) from the Hamiltonian.

    P = U2 U1^-1 from the stable invariant subspace [U1; U2] of H = [[A, -S], [-Q, -A']]
    (2n x 2n); its ordered real Schur form puts the n eigenvalues with Re < 0 first (dgees,
    then dtrsen). H is first balanced, Hb = D^-1 H D with D diagonal (dgebal, powers of 2),
    when that shrinks ||H||_F more than BALANCE_GAIN; the subspace of H is then D times
    that of Hb. Refusals: SCHUR (fig[EXTRA]: DGEES or DTRSEN), IMAGINARY_AXIS (fig[EXTRA:]:
    Re and Im of the eigenvalue, ||H||_F, balanced 0/1, its condition s), STABLE_COUNT,
    NOT_GRAPH (fig[EXTRA]: the LU pivot that is 0).
    """
    n = A.shape[0]
    H = np.empty((2 * n, 2 * n))
    H[:n, :n] = A
    H[:n, n:] = -S
    H[n:, :n] = -Q
    H[n:, n:] = -A.T
    P = np.zeros((n, n))
    closed_loop = np.zeros(n)
    nu = fro(H)
    info_b, Hb, scale = balance(H)
    nu_b = fro(Hb)
    balanced = info_b == 0 and nu > BALANCE_GAIN * nu_b
    if balanced:
        H, nu = Hb, nu_b
    info, T, Z, wr, wi, sdim = schur(H)
    if info != 0:  # dgees: QR failed; dtrsen 1: reordering failed (ill-conditioned)
        fig = _figures(SCHUR, float(info), 0.0)
        # dgees without vectors fails where dgees with them did (the same QR on T)
        fig[EXTRA] = DGEES if np.isnan(eig_real_max(H)) else DTRSEN
        return SCHUR, P, closed_loop, fig
    found, re, bound, s, lam_re, lam_im = _axis_test(T, wr, wi, nu)
    if found:
        fig = _figures(IMAGINARY_AXIS, re, bound)
        fig[EXTRA] = lam_re
        fig[EXTRA + 1] = lam_im
        fig[EXTRA + 2] = nu
        fig[EXTRA + 3] = 1.0 if balanced else 0.0
        fig[EXTRA + 4] = s
        return IMAGINARY_AXIS, P, closed_loop, fig
    if sdim != n:
        return STABLE_COUNT, P, closed_loop, _figures(STABLE_COUNT, float(sdim), float(n))
    if balanced:
        Z = scale.reshape((2 * n, 1)) * Z
    # P U1 = U2  <=>  U1' P' = U2'
    info, Pt = gesv(np.ascontiguousarray(Z[:n, :n].T), np.ascontiguousarray(Z[n:, :n].T))
    if info != 0:
        fig = _figures(NOT_GRAPH, 0.0, 0.0)
        fig[EXTRA] = float(info)
        return NOT_GRAPH, P, closed_loop, fig
    return OK, np.ascontiguousarray(Pt.T), wr[:n].copy(), _figures(OK, 0.0, 0.0)


@kernel
def check(
    A: FloatArray,
    S: FloatArray,
    Q: FloatArray,
    P: FloatArray,
    tol: float,
    closed_loop: FloatArray,
    have_closed_loop: bool,
) -> tuple[int, FloatArray, float, FloatArray]:
    """Check a candidate: (code, symmetrized P, relative residual, figures).

    Checks, in order: symmetric, residual <= tol (also catches nan), A - S P Hurwitz
    (the candidate is the stabilizing solution), P positive definite (Cholesky; a
    stabilizing P that fails it is named SEMIDEFINITE or INDEFINITE, fig[EXTRA] its
    largest |eigenvalue|). For the Hurwitz check:
    * have_closed_loop (Schur path: closed_loop the real parts (n,) of the eigenvalues of
      the invariant subspace P came from): H [I; P] = [I; P](A - SP) holds exactly when
      P solves eq. 7.102, and [I; P] spans that subspace, so eig(A - SP) are those
      eigenvalues; the residual check above makes the identity hold.
    * else, with P > 0, the Lyapunov certificate (A - SP)'P + P(A - SP) = A'P + PA - 2 PSP
      < 0 (one Cholesky), and eigenvalues of A - SP only when that is inconclusive or P is
      not positive definite.
    """
    nP = fro(P)
    asym = fro(P - P.T) / nP if nP > 0.0 else 0.0
    if asym > SYMMETRY_TOL:
        # The symmetric part is the nearest symmetric matrix, so P is at least asym / 2
        # (relative) from the solution, which is symmetric.
        return SYMMETRY, P, math.nan, _figures(SYMMETRY, asym, SYMMETRY_TOL)
    P = 0.5 * (P + P.T)
    lin, PSP, res = terms(A, S, Q, P)
    if not res <= tol:
        return RESIDUAL, P, res, _figures(RESIDUAL, res, tol)
    definite = positive_definite(P)
    re = -math.inf
    if have_closed_loop:
        re = np.max(closed_loop)
    elif not definite or not positive_definite(2.0 * PSP - lin):
        # -(Ac'P + P Ac) > 0 with P > 0 proves Ac Hurwitz; otherwise the eigenvalues decide
        re = eig_real_max(A - S @ P)
    if not re < 0.0:
        return NOT_HURWITZ, P, res, _figures(NOT_HURWITZ, re, 0.0)
    if not definite:
        eig = eigvalsh(P)
        lo = eig[0]
        top = np.max(np.abs(eig))
        code = SEMIDEFINITE if lo >= -PSD_TOL * top else INDEFINITE
        fig = _figures(code, lo, -PSD_TOL * top)
        fig[EXTRA] = top
        return code, P, res, fig
    return OK, P, res, _figures(OK, 0.0, 0.0)


@kernel
def solve(
    A: FloatArray,
    S: FloatArray,
    Q: FloatArray,
    P0: FloatArray,
    have_P0: bool,
    method: int,
    tol: float,
) -> tuple[int, FloatArray, float, int, int, FloatArray]:
    """The checked stabilizing solution of A'P + PA + Q - P S P = 0.

    P0 (n x n): the warm start, read where have_P0; method FAST or NEWTON (`METHODS`).
    Returns (code, P, residual, Newton steps, how (BY_NEWTON, BY_SCHUR, BY_SCHUR_NEWTON),
    figures); P is the solution where code is OK.
    """
    step_tol = math.sqrt(0.1 * tol)  # Newton: error after a step ~ (step size)^2
    no_closed_loop = np.zeros(0)
    if method == NEWTON and have_P0:
        P, k = newton(A, S, Q, P0, step_tol, NEWTON_MAX_ITER)
        code, Pc, res, fig = check(A, S, Q, P, tol, no_closed_loop, False)
        if code == OK:
            return OK, Pc, res, k, BY_NEWTON, fig
        # not converged, or converged to a non-stabilizing P: the Schur form decides
    code, P, closed_loop, fig = hamiltonian_p(A, S, Q)
    if code != OK:
        if not have_P0 or code != SCHUR:
            return code, P, math.nan, 0, BY_SCHUR, fig
        P, k = newton(A, S, Q, P0, step_tol, NEWTON_MAX_ITER)
        code, Pc, res, fig = check(A, S, Q, P, tol, no_closed_loop, False)
        return code, Pc, res, k, BY_NEWTON, fig
    code, Pc, res, fig = check(A, S, Q, P, tol, closed_loop, True)
    if code != RESIDUAL:
        return code, Pc, res, 0, BY_SCHUR, fig
    P, k = newton(A, S, Q, P, step_tol, 2)  # refine a poorly scaled Schur P
    code, Pc, res, fig = check(A, S, Q, P, tol, no_closed_loop, False)
    return code, Pc, res, k, BY_SCHUR_NEWTON, fig


@kernel
def solve_hinf(
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    r: float,
    rho: float,
    L: FloatArray,
    identity_L: bool,
    P0: FloatArray,
    have_P0: bool,
    method: int,
    tol: float,
) -> tuple[int, FloatArray, float, int, int, FloatArray]:
    """`solve` of eq. 7.102 with S = `hinf_s(B, r, rho, L, identity_L)`."""
    return solve(A, hinf_s(B, r, rho, L, identity_L), Q, P0, have_P0, method, tol)


@kernel
def feasible(
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    r: float,
    rho: float,
    L: FloatArray,
    identity_L: bool,
) -> tuple[int, FloatArray]:
    """(code, figures) of the fast solve of eq. 7.102 at rho (no warm start, tol TOL)."""
    n = A.shape[0]
    out = solve_hinf(A, B, Q, r, rho, L, identity_L, np.zeros((n, n)), False, FAST, TOL)
    return out[0], out[5]


@kernel
def min_rho_kernel(
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    r: float,
    L: FloatArray,
    identity_L: bool,
    lo: float,
    hi: float,
    rtol: float,
) -> tuple[int, float, FloatArray]:
    """(code, rho, figures): the bisection of `min_rho`.

    OK: rho is the result. NO_FEASIBLE_RHO: rho is the ceiling passed, fig[VALUE] the last
    infeasible rho. Any other code: LQR (rho = inf) is refused by that check (its figures).
    """
    code, fig = feasible(A, B, Q, r, math.inf, L, identity_L)
    if code != OK:
        return code, math.inf, fig
    if feasible(A, B, Q, r, lo, L, identity_L)[0] == OK:
        return OK, lo, fig
    while feasible(A, B, Q, r, hi, L, identity_L)[0] != OK:
        lo, hi = hi, hi * 10.0
        if hi > 1e12:
            return NO_FEASIBLE_RHO, hi, _figures(NO_FEASIBLE_RHO, lo, 1e12)
    while hi > lo * (1.0 + rtol):
        mid = math.sqrt(lo * hi)
        if feasible(A, B, Q, r, mid, L, identity_L)[0] == OK:
            hi = mid
        else:
            lo = mid
    return OK, hi, fig


SOLVE = Entry(solve)
CHECK = Entry(check)
MIN_RHO = Entry(min_rho_kernel)


# ------------------------------------------------------------------ the refusals: one table


def _schur_reason(f: FloatArray, n: int) -> str:
    routine = "dtrsen" if f[EXTRA] == DTRSEN else "dgees"
    return (
        f"Schur decomposition of the Hamiltonian failed: LAPACK {routine} info "
        f"{int(f[VALUE])} (!= 0)"
    )


def _axis_reason(f: FloatArray, n: int) -> str:
    re, bound, lam_re, lam_im, nu, balanced, s = (
        f[VALUE], f[THRESHOLD], *f[EXTRA : EXTRA + 5]
    )  # fmt: skip
    return (
        f"Hamiltonian eigenvalue {lam_re:.3e}{lam_im:+.3e}i is within rounding of "
        f"the imaginary axis: |Re| {re:.1e} <= {bound:.1e} = {IMAG_AXIS_MARGIN:g} eps "
        f"||H||_F / s (||H||_F {nu:.1e}{' balanced' if balanced else ''}, "
        f"condition s {s:.1e}), so no stabilizing solution can be told apart"
    )


def _definite_reason(semi: bool) -> Callable[[FloatArray, int], str]:
    def reason(f: FloatArray, n: int) -> str:
        lo, top = f[VALUE], f[EXTRA]
        if semi:
            return (
                f"a stabilizing solution exists but is only semidefinite (min eigenvalue "
                f"{lo:.2e} >= -{PSD_TOL:.0e} x its largest {top:.2e}), and the H-infinity "
                f"use needs P > 0"
            )
        return (
            f"the stabilizing solution is indefinite (min eigenvalue {lo:.2e} < -{PSD_TOL:.0e} "
            f"x its largest {top:.2e}), and the H-infinity use needs P > 0"
        )

    return reason


# code -> (the check it names, its reason from the figures and n)
_REASONS: dict[int, tuple[RiccatiCheck, Callable[[FloatArray, int], str]]] = {
    SCHUR: (RiccatiCheck.SCHUR, _schur_reason),
    IMAGINARY_AXIS: (RiccatiCheck.IMAGINARY_AXIS, _axis_reason),
    STABLE_COUNT: (
        RiccatiCheck.STABLE_COUNT,
        lambda f, n: (
            f"{int(f[VALUE])} of the {2 * n} Hamiltonian eigenvalues counted stable, not n = {n}"
        ),
    ),
    NOT_GRAPH: (
        RiccatiCheck.NOT_GRAPH,
        lambda f, n: (
            f"stable subspace of the Hamiltonian is not a graph: U1 is singular "
            f"(LU pivot {int(f[EXTRA])} of {n} is exactly 0)"
        ),
    ),
    SYMMETRY: (
        RiccatiCheck.SYMMETRY,
        lambda f, n: (
            f"P not symmetric: relative asymmetry {f[VALUE]:.1e} > "
            f"{SYMMETRY_TOL:.0e} (so P is at least {f[VALUE] / 2:.1e}, relative, from the "
            f"solution)"
        ),
    ),
    RESIDUAL: (
        RiccatiCheck.RESIDUAL,
        lambda f, n: f"residual {f[VALUE]:.1e} (relative) exceeds {f[THRESHOLD]:.0e}",
    ),
    NOT_HURWITZ: (
        RiccatiCheck.NOT_HURWITZ,
        lambda f, n: (
            f"A - S P not Hurwitz: max Re eig {f[VALUE]:.2e} >= 0 (P is not the "
            f"stabilizing solution)"
        ),
    ),
    SEMIDEFINITE: (RiccatiCheck.SEMIDEFINITE, _definite_reason(True)),
    INDEFINITE: (RiccatiCheck.INDEFINITE, _definite_reason(False)),
    NO_FEASIBLE_RHO: (
        RiccatiCheck.NO_FEASIBLE_RHO,
        lambda f, n: (
            f"no feasible rho up to {f[VALUE]:g}, the search's ceiling 1e12, "
            f"although LQR is feasible"
        ),
    ),
}


def refusal(rho: float, code: int, fig: FloatArray, n: int) -> RiccatiInfeasible:
    """The RiccatiInfeasible of a kernel's refusal `code` with its figures (n: the order)."""
    check_, reason = _REASONS[code]
    return RiccatiInfeasible(
        rho,
        reason(fig, n),
        check=check_,
        value=float(fig[VALUE]),
        threshold=float(fig[THRESHOLD]),
    )


# ------------------------------------------------------------------ the Python API


def riccati_s(B: FloatArray, *, r: float, rho: float, L: FloatArray | None = None) -> FloatArray:
    """S = (2/r) B B' - (1/rho^2) L L' (n x n) of eq. 7.102; L = None is the identity."""
    B = np.ascontiguousarray(B, dtype=np.float64)
    Lm, identity = _disturbance(L, B.shape[0])
    return hinf_s(B, float(r), float(rho), Lm, identity)


def _disturbance(L: FloatArray | None, n: int) -> tuple[FloatArray, bool]:
    """(L as the kernels take it, whether it is the identity): None is I_n."""
    if L is None:
        return np.zeros((n, 0)), True
    return np.ascontiguousarray(L, dtype=np.float64), False


def residual_of(A: FloatArray, S: FloatArray, Q: FloatArray, P: FloatArray) -> float:
    """||A'P + PA + Q - PSP||_F / (||Q||_F + ||A'P + PA||_F + ||PSP||_F) at a symmetric P."""
    f64 = np.float64
    return float(
        terms(np.asarray(A, f64), np.asarray(S, f64), np.asarray(Q, f64), np.asarray(P, f64))[2]
    )


def lyapunov(M: FloatArray, C: FloatArray) -> FloatArray:
    """X (n x n) with M'X + XM = C (C symmetric), symmetrized (`lyapunov_kernel`)."""
    f64 = np.float64
    return lyapunov_kernel(  # type: ignore[no-any-return]
        np.ascontiguousarray(M, dtype=f64), np.ascontiguousarray(C, dtype=f64)
    )


def _matrix(name: str, X: object, rows: int | None, cols: int | None) -> FloatArray:
    """X as a float64 C matrix with the given rows/cols (None: any); ValueError naming `name`."""
    a = np.ascontiguousarray(X, dtype=np.float64)
    if (
        a.ndim != 2
        or (rows is not None and a.shape[0] != rows)
        or (cols is not None and a.shape[1] != cols)
    ):
        want = f"{'?' if rows is None else rows} x {'?' if cols is None else cols}"
        raise ValueError(f"{name} must be a {want} matrix, got shape {a.shape}")
    return a


def _square(A: object) -> FloatArray:
    a = _matrix("A", A, None, None)
    if a.shape[1] != a.shape[0]:
        raise ValueError(f"A must be square, got shape {a.shape}")
    return a


def _solution(
    A: FloatArray,
    S: FloatArray,
    Q: FloatArray,
    *,
    rho: float,
    P0: FloatArray | None,
    method: str,
    tol: float,
    backend: Backend,
) -> AreSolution:
    """The `SOLVE` entry on validated arguments, its refusal raised."""
    n = A.shape[0]
    warm = P0 is not None
    code, P, res, k, how, fig = SOLVE.run(backend)(
        A, S, Q, P0 if P0 is not None else np.zeros((n, n)), warm, METHODS[method], float(tol)
    )
    if code != OK:
        raise refusal(rho, code, fig, n)
    return AreSolution(P, float(res), int(k), HOW[how])


def solve_are(
    A: FloatArray,
    S: FloatArray,
    Q: FloatArray,
    *,
    P0: FloatArray | None = None,
    method: Literal["fast", "newton"] = "fast",
    tol: float = TOL,
    backend: Backend = "interpreted",
) -> AreSolution:
    """The stabilizing solution P of A'P + PA + Q - P S P = 0, checked.

    A: (n x n); S: (n x n) symmetric, B R^-1 B' for the CARE A'P + PA + Q - P B R^-1 B' P = 0
    and (2/r) BB' - (1/rho^2) LL' for eq. 7.102; Q: (n x n) symmetric. method, P0, tol and
    backend as in `solve_hinf_are`. The refusals (RiccatiInfeasible) carry rho = inf.
    """
    A = _square(A)
    n = A.shape[0]
    S = _matrix("S", S, n, n)
    Q = _matrix("Q", Q, n, n)
    if method not in ("fast", "newton"):
        raise ValueError(f"method must be 'fast' or 'newton', got {method!r}")
    if P0 is not None:
        P0 = _matrix("P0", P0, n, n)
    return _solution(A, S, Q, rho=math.inf, P0=P0, method=method, tol=tol, backend=backend)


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
        return np.ascontiguousarray(scipy.linalg.solve_continuous_are(A, Baug, Q, R))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RiccatiInfeasible(rho, f"scipy: {exc}", check=RiccatiCheck.SCIPY) from None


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
    tol: float = TOL,
    backend: Backend = "interpreted",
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
    backend: where the kernels run ("interpreted": as written; "compiled": numba).

    Raises ValueError (naming the argument) on bad shapes or values and
    RiccatiInfeasible when no checked stabilizing solution is found.
    """
    A = _square(A)
    n = A.shape[0]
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
        P = _scipy(A, B, Q, r, rho, L)
        code, P, res, fig = CHECK.run(backend)(A, S, Q, P, float(tol), np.zeros(0), False)
        if code != OK:
            raise refusal(rho, code, fig, n)
        return AreSolution(P, float(res), 0, "scipy")
    if method not in ("fast", "newton"):
        raise ValueError(f"method must be 'fast', 'newton' or 'scipy', got {method!r}")
    if P0 is not None:
        P0 = _matrix("P0", P0, n, n)
    return _solution(A, S, Q, rho=rho, P0=P0, method=method, tol=tol, backend=backend)


def is_feasible(
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    *,
    r: float,
    rho: float,
    L: FloatArray | None = None,
    backend: Backend = "interpreted",
) -> bool:
    """True when eq. 7.102 has a checked stabilizing solution at this rho."""
    try:
        solve_hinf_are(A, B, Q, r=r, rho=rho, L=L, backend=backend)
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
    backend: Backend = "interpreted",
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
    if not r > 0.0:
        raise ValueError(f"r must be > 0, got {r}")
    A = _square(A)
    n = A.shape[0]
    B = _matrix("B", B, n, None)
    Q = _matrix("Q", Q, n, n)
    Lm, identity = _disturbance(None if L is None else _matrix("L", L, n, None), n)
    code, rho, fig = MIN_RHO.run(backend)(
        A, B, Q, float(r), Lm, identity, float(lo), float(hi), float(rtol)
    )
    if code == OK:
        return float(rho)
    if code == NO_FEASIBLE_RHO:
        raise refusal(float(rho), code, fig, n)
    lqr = refusal(math.inf, code, fig, n)
    raise RiccatiInfeasible(
        math.inf,
        f"even LQR (rho = inf) is infeasible: {lqr.reason}",
        check=lqr.check,
        value=lqr.value,
        threshold=lqr.threshold,
    )
