"""The H-infinity attenuation check: did a run keep the promise of eqs. 7.36 / 7.112?

The chapter's Lyapunov argument (eqs. 7.98-7.111, with V = (1/2) e'Pe and P solving
A'P + PA + Q - P((2/r) BB' - (1/rho^2) LL')P = 0, docs/mathematics.md) ends in

    2V(T) + int_0^T e'Qe dt <= 2V(0) + rho^2 int_0^T |d|^2 dt          (7.36 / 7.112)

for the error dynamics e_dot = A e + B (u - u_ref) + L d, d the aggregate disturbance
and modelling error. With the feedback u - u_ref = -(1/r) B'P e of the TRUE error,
P constant and d defined as the residual of those dynamics, 7.111 is an identity plus a
square: 2 V_dot + e'Qe - rho^2 |d|^2 = -|rho d - (1/rho) L'P e|^2 <= 0. A run departs
from it because the controller feeds back the estimate, holds u over a control period,
re-solves P at every step, clips or raises rho; and d itself is as large as the plant
is unlike the model. The check measures where the inequality still holds.

From the samples of a run at the control steps t_k (k = 0..N-1, interval j from t_j to
t_j+1, h_j = t_j+1 - t_j, per interval the P_j, A_j, B_j, rho_j the controller used):

  d estimate (L = I: d is the residual; otherwise its least-squares L^+ residual):
      d_j = L^+ [ (e_j+1 - e_j) / h_j - A_j (e_j + e_j+1)/2 - B_j (u_j - (u_ref,j + u_ref,j+1)/2) ]
    (midpoint rule: second order in h on a linear system with held input; angle
    entries of e_j+1 - e_j wrapped)
  V with a changing P: on interval j the P_j in force is frozen, the argument's per-
    interval reading ("for the ith time interval", Sect. 7.4.5), so
      2 dV_j = e_j+1' P_j e_j+1 - e_j' P_j e_j
    and the jumps e_j+1' (P_j+1 - P_j) e_j+1 that V(t) = (1/2) e' P(t) e adds at the
    step boundaries are summed apart (`jumps`, and `ratio_with_jumps`).
  int e'Qe by the trapezoid rule; int |d|^2 = sum_j h_j |d_j|^2.
  running inequality at t_k:  lhs_k = sum_{j<k} (2 dV_j + int_j e'Qe)
                              <=  rhs_k = sum_{j<k} rho_j^2 h_j |d_j|^2
  ratio = lhs_N-1 / rhs_N-1 (<= 1: the promise held at T);
  held = fraction of k = 1..N-1 at which lhs_k <= rhs_k;
  held_pointwise = fraction of intervals with 2 dV_j + int_j e'Qe <= rho_j^2 h_j |d_j|^2
    (eq. 7.111 per interval);
  rho_min = sqrt(max_k lhs_k / D_k), D_k = sum_{j<k} h_j |d_j|^2: the smallest constant
    rho for which the running inequality would have held at every step, the run's e, d
    and P kept as they were (inf when lhs_k > 0 where D_k = 0; 0 when lhs_k <= 0 always).
Intervals with a non-finite P, A, B, e, u or d contribute nothing and are counted out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from unimoto.models.base import FloatArray, wrap_angle


@dataclass(frozen=True)
class AttenuationCheck:
    """The check of eq. 7.112 over a run (see the module docstring).

    d: (N-1 x k) disturbance estimate per interval; lhs, rhs, d_energy: (N,) running sums
    (0 at t_0); jumps: (N-1,) the P-change terms left out of lhs.
    ratio, ratio_with_jumps, held, held_pointwise, rho_min: floats (nan where undefined:
    rhs = 0 or rho infinite); intervals: the intervals that counted.
    """

    d: FloatArray
    lhs: FloatArray
    rhs: FloatArray
    d_energy: FloatArray
    jumps: FloatArray
    ratio: float
    ratio_with_jumps: float
    held: float
    held_pointwise: float
    rho_min: float
    intervals: int

    def summary(self) -> dict[str, float | int]:
        return {
            "ratio": self.ratio,
            "ratio_with_jumps": self.ratio_with_jumps,
            "held": self.held,
            "held_pointwise": self.held_pointwise,
            "rho_min": self.rho_min,
            "lhs": float(self.lhs[-1]) if len(self.lhs) else math.nan,
            "rhs": float(self.rhs[-1]) if len(self.rhs) else math.nan,
            "d_energy": float(self.d_energy[-1]) if len(self.d_energy) else math.nan,
            "jumps": float(np.sum(self.jumps)),
            "intervals": self.intervals,
        }


def quad(x: FloatArray, M: FloatArray, y: FloatArray | None = None) -> FloatArray:
    """x_k' M_k y_k (K,) for x, y (K x n) and M (K x n x n) or (n x n)."""
    y = x if y is None else y
    if M.ndim == 2:
        return np.asarray(np.einsum("ki,ij,kj->k", x, M, y))
    return np.asarray(np.einsum("ki,kij,kj->k", x, M, y))


def disturbance_estimate(
    t: FloatArray,
    e: FloatArray,
    u: FloatArray,
    u_ref: FloatArray,
    A: FloatArray,
    B: FloatArray,
    *,
    L: FloatArray | None = None,
    angle_states: Sequence[int] = (),
) -> FloatArray:
    """d_j (N-1 x k) of each interval (module docstring) from samples t (N,), e (N x n),
    u, u_ref (N x m) and the per-interval A (N-1 x n x n), B (N-1 x n x m); L (n x k),
    None = I (d is the residual itself)."""
    t, e = np.asarray(t, dtype=np.float64), np.asarray(e, dtype=np.float64)
    h = np.diff(t)
    de = np.diff(e, axis=0)
    if angle_states:
        idx = list(angle_states)
        de[:, idx] = wrap_angle(de[:, idx])
    e_mid = e[:-1] + 0.5 * de
    u_t = np.asarray(u)[:-1] - 0.5 * (np.asarray(u_ref)[:-1] + np.asarray(u_ref)[1:])
    res = (
        de / h[:, None]
        - np.einsum("kij,kj->ki", A[: len(h)], e_mid)
        - np.einsum("kij,kj->ki", B[: len(h)], u_t)
    )
    if L is None:
        return np.asarray(res)
    return np.asarray(res @ np.linalg.pinv(np.asarray(L, dtype=np.float64)).T)


def attenuation_check(
    t: FloatArray,
    e: FloatArray,
    u: FloatArray,
    u_ref: FloatArray,
    P: FloatArray,
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    rho: FloatArray | float,
    *,
    L: FloatArray | None = None,
    angle_states: Sequence[int] = (),
) -> AttenuationCheck:
    """Eq. 7.112 over a run: samples t (N,), true tracking error e (N x n), applied input
    u and feedforward u_ref (N x m); the controller's P (N-1 x n x n or N x n x n, the
    last row unused), A, B likewise, rho (N-1,) or a float; Q (n x n); L (n x k) or None."""
    t, e = np.asarray(t, dtype=np.float64), np.asarray(e, dtype=np.float64)
    N = len(t)
    J = max(N - 1, 0)
    P, A, B = (np.asarray(a, dtype=np.float64) for a in (P, A, B))
    rho_a = np.asarray(rho, dtype=np.float64)
    rho_j = np.full(J, float(rho_a)) if rho_a.ndim == 0 else rho_a[:J]
    if J == 0:
        z = np.zeros(N)
        nan = math.nan
        return AttenuationCheck(
            np.zeros((0, e.shape[1])), z, z, z, z[:0], nan, nan, nan, nan, nan, 0
        )
    h = np.diff(t)
    d = disturbance_estimate(t, e, u, u_ref, A, B, L=L, angle_states=angle_states)
    Pj = P[:J]
    lyap = quad(e[1:], Pj) - quad(e[:-1], Pj)
    eqe = 0.5 * h * (quad(e[:-1], Q) + quad(e[1:], Q))
    dd = h * np.einsum("ki,ki->k", d, d)
    jumps = np.zeros(J)
    if len(P) >= J and J > 1:
        jumps[:-1] = quad(e[1:J], P[1:J] - P[: J - 1])
    ok = np.isfinite(lyap) & np.isfinite(eqe) & np.isfinite(dd) & ~np.isnan(rho_j)
    jumps = np.where(ok & np.isfinite(jumps), jumps, 0.0)
    lyap, eqe, dd = (np.where(ok, a, 0.0) for a in (lyap, eqe, dd))
    inf_rho = np.isinf(rho_j)
    with np.errstate(invalid="ignore"):
        rdd = np.where(dd > 0.0, rho_j**2 * dd, 0.0)  # rho = inf with d = 0 counts 0
    step_lhs = lyap + eqe

    def running(x: FloatArray) -> FloatArray:
        return np.concatenate(([0.0], np.cumsum(x)))

    lhs, rhs, D = running(step_lhs), running(rdd), running(dd)
    last_ok = rhs[-1] > 0.0 and np.isfinite(rhs[-1])
    ratio = float(lhs[-1] / rhs[-1]) if last_ok else math.nan
    ratio_j = float((lhs[-1] + np.sum(jumps)) / rhs[-1]) if last_ok else math.nan
    held = float(np.mean(lhs[1:] <= rhs[1:]))
    pointwise = step_lhs <= rdd
    held_pw = float(np.mean(pointwise[ok])) if ok.any() else math.nan
    pos = lhs[1:] > 0.0
    if not pos.any():
        rho_min = 0.0
    elif np.any(pos & (D[1:] <= 0.0)):
        rho_min = math.inf
    else:
        rho_min = float(np.sqrt(np.max(lhs[1:][pos] / D[1:][pos])))
    if inf_rho[ok].all() and ok.any():
        ratio = ratio_j = math.nan  # LQR: no finite attenuation was promised
    return AttenuationCheck(
        d=d,
        lhs=lhs,
        rhs=rhs,
        d_energy=D,
        jumps=jumps,
        ratio=ratio,
        ratio_with_jumps=ratio_j,
        held=held,
        held_pointwise=held_pw,
        rho_min=rho_min,
        intervals=int(np.count_nonzero(ok)),
    )
