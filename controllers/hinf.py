"""The nonlinear H-infinity controller (Sects. 7.2.4 and 7.4.4) and its LQR special case.

At every control step the model is linearized at the operating point
(x(t), u(t - Ts)) (eqs. 7.12-7.13), the Riccati equation 7.102 is solved (see
controllers/riccati.py), and

    u = u_ref(t) - (1/r) B'P e,   e = x - x_ref (angles wrapped)       (7.27 + feedforward)

or, with feedforward=False, the seed's literal law u = -(1/r) B'P e (7.27 / 7.103),
which leaves a steady error on a moving reference (docs/mathematics.md). The same
object serves any `Model` (unicycle n = 3, motorcycle n = 7, L = I_n as in the
seed). rho = inf is LQR (`LqrController`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from unimoto.controllers.base import StepInfo
from unimoto.controllers.riccati import Method, min_rho, solve_hinf_are
from unimoto.models.base import FloatArray, Model, Reference
from unimoto.models.belief import Belief
from unimoto.models.errors import RiccatiInfeasible

OnInfeasible = Literal["error", "hold", "raise_rho"]


@dataclass(frozen=True)
class RiccatiStats:
    """What the controller's Riccati solves did over a run (the metrics' "riccati" entry).

    solves: control steps that solved (or tried to solve) eq. 7.102.
    infeasible: steps at which the configured rho had no stabilizing solution.
    median_us: median wall time per step of the solve, fallbacks included [us] (nan if none).
    rho_used_max: largest rho actually used (inf for LQR; nan before the first step).
    """

    solves: int
    infeasible: int
    median_us: float
    rho_used_max: float


def riccati_stats(
    solve_us: Sequence[float] | FloatArray,
    feasible: Sequence[bool] | np.ndarray,
    rho_used: Sequence[float] | FloatArray,
) -> RiccatiStats:
    """RiccatiStats of per-step records (N,): solve time [us] (nan where no solve ran),
    feasibility at the configured rho, rho used (nan where none was)."""
    us = np.asarray(solve_us, dtype=np.float64)
    solved = np.isfinite(us)
    rho = np.asarray(rho_used, dtype=np.float64)
    rho = rho[~np.isnan(rho)]
    return RiccatiStats(
        solves=int(np.count_nonzero(solved)),
        infeasible=int(np.count_nonzero(~np.asarray(feasible, dtype=bool))),
        median_us=float(np.median(us[solved])) if solved.any() else math.nan,
        rho_used_max=float(np.max(rho)) if len(rho) else math.nan,
    )


def hinf_input(
    B: FloatArray, P: FloatArray, e: FloatArray, *, r: float, u_ref: FloatArray | None
) -> FloatArray:
    """Eq. 7.27: u = -(1/r) B'P e, plus the feedforward u_ref (m,) when given.

    B: (n x m); P: (n x n); e: (n,) tracking error x - x_ref.
    """
    u = -(1.0 / r) * (B.T @ (P @ e))
    return u if u_ref is None else u + u_ref


class HinfController:
    """Nonlinear H-infinity tracking controller; see the module docstring.

    Keyword-only options:
      model: the paper model (its `jacobians` and `error` are used).
      r: control weight (> 0); rho: attenuation (> 0, math.inf for LQR).
      q: the n diagonal entries of Q (> 0), in the model's state order.
      L: (n x k) disturbance input matrix, None = I_n (the seed's choice).
      feedforward: add u_ref(t) to the feedback (False: the literal eq. 7.27).
      on_infeasible: when eq. 7.102 has no solution at rho: "error" raises
        RiccatiInfeasible; "hold" keeps the last feasible P (raises if there is none
        yet); "raise_rho" solves at min_rho * rho_margin at this operating point
        (and holds when even LQR is infeasible there).
      rho_margin: factor (>= 1) on min_rho for "raise_rho".
      solver: "fast" | "newton" | "scipy" (see `solve_hinf_are`).
      u_min, u_max: optional (m,) input bounds (None: unbounded).
    """

    def __init__(
        self,
        *,
        model: Model,
        r: float,
        rho: float,
        q: Sequence[float],
        L: FloatArray | None = None,
        feedforward: bool = True,
        on_infeasible: OnInfeasible = "raise_rho",
        rho_margin: float = 1.5,
        solver: Method = "fast",
        u_min: Sequence[float] | None = None,
        u_max: Sequence[float] | None = None,
        feedforward_lead: float = 0.0,
    ) -> None:
        n, m = model.n, model.m
        if not r > 0.0:
            raise ValueError(f"r must be > 0, got {r}")
        if not rho > 0.0:
            raise ValueError(f"rho must be > 0, got {rho}")
        qa = np.asarray(q, dtype=np.float64)
        if qa.shape != (n,) or not np.all(qa > 0.0):
            raise ValueError(f"q must be {n} positive numbers (diag of Q), got {list(q)}")
        if L is not None:
            L = np.asarray(L, dtype=np.float64)
            if L.ndim != 2 or L.shape[0] != n:
                raise ValueError(f"L must be a {n} x k matrix, got shape {L.shape}")
        if on_infeasible not in ("error", "hold", "raise_rho"):
            raise ValueError(f"on_infeasible must be error|hold|raise_rho, got {on_infeasible!r}")
        if not rho_margin >= 1.0:
            raise ValueError(f"rho_margin must be >= 1, got {rho_margin}")
        if solver not in ("fast", "newton", "scipy"):
            raise ValueError(f"solver must be fast|newton|scipy, got {solver!r}")
        self.model = model
        self.r = float(r)
        self.rho = float(rho)
        self.Q = np.diag(qa)
        self.L = L
        self.feedforward = feedforward
        # The input is held for one control period Ts (zero-order hold); evaluating the
        # feedforward u* at t + Ts/2 (the midpoint rule) makes the held input move the
        # model along the reference to second order in Ts instead of first.
        self.feedforward_lead = float(feedforward_lead)
        self.on_infeasible: OnInfeasible = on_infeasible
        self.rho_margin = float(rho_margin)
        self.solver: Method = solver
        self.u_min = None if u_min is None else _bound("u_min", u_min, m)
        self.u_max = None if u_max is None else _bound("u_max", u_max, m)
        self.reset(np.zeros(m))

    def reset(self, u0: FloatArray) -> None:
        """Start a run: u0 (m,) is u(t - Ts) for the first linearization; statistics cleared.

        u0 should move the model (e.g. the reference's u_ref(0)): the unicycle at
        v = 0 is not stabilizable, so no Riccati solution exists there.
        """
        self._u_prev = np.array(u0, dtype=np.float64)
        self._P: FloatArray | None = None
        self._rho_P = math.nan  # rho at which _P was solved
        self._info = StepInfo()
        # Per step: solve time [us], feasible at the configured rho, rho used (the stats).
        self._steps: list[tuple[float, bool, float]] = []

    @property
    def info(self) -> StepInfo:
        return self._info

    @property
    def P(self) -> FloatArray | None:
        """The P (n x n) used at the last step (None before the first)."""
        return self._P

    def stats(self) -> RiccatiStats:
        """What this controller's solves did since its reset."""
        us, feasible, rho = zip(*self._steps, strict=True) if self._steps else ((), (), ())
        return riccati_stats(us, feasible, rho)

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        x = belief.x
        A, B = self.model.jacobians(x, self._u_prev)  # eqs. 7.12-7.13 at (x(t), u(t - Ts))
        t0 = time.perf_counter()
        try:
            P, rho_used, feasible = self._solve(A, B)
        except RiccatiInfeasible:
            self._steps.append(((time.perf_counter() - t0) * 1e6, False, math.nan))
            raise
        us = (time.perf_counter() - t0) * 1e6
        self._steps.append((us, feasible, rho_used))
        self._P, self._rho_P = P, rho_used
        e = self.model.error(x, ref.state(t))
        u_ref = ref.input(t + self.feedforward_lead) if self.feedforward else None
        u = hinf_input(B, P, e, r=self.r, u_ref=u_ref)
        if self.u_min is not None or self.u_max is not None:
            u = np.clip(u, self.u_min, self.u_max)
        self._u_prev = u
        self._info = StepInfo(rho_used=rho_used, feasible=feasible, solve_us=us, P=P, A=A, B=B)
        return u

    def _solve(self, A: FloatArray, B: FloatArray) -> tuple[FloatArray, float, bool]:
        """(P, rho used, feasible at the configured rho) at this operating point."""
        try:
            sol = solve_hinf_are(
                A, B, self.Q, r=self.r, rho=self.rho, L=self.L, P0=self._P, method=self.solver
            )
            return sol.P, self.rho, True
        except RiccatiInfeasible:
            if self.on_infeasible == "error":
                raise
        if self.on_infeasible == "raise_rho" and math.isfinite(self.rho):
            try:
                # self.rho is infeasible here, so it brackets rho* from below.
                rho_i = self.rho_margin * min_rho(
                    A, B, self.Q, r=self.r, L=self.L, lo=self.rho, hi=max(1e3, 10.0 * self.rho)
                )
                sol = solve_hinf_are(
                    A, B, self.Q, r=self.r, rho=rho_i, L=self.L, P0=self._P, method=self.solver
                )
                return sol.P, rho_i, False
            except RiccatiInfeasible:
                pass  # even LQR is infeasible here: hold
        if self._P is None:
            raise RiccatiInfeasible(self.rho, "infeasible at the first step: no P to hold")
        return self._P, self._rho_P, False


class LqrController(HinfController):
    """LQR tracking baseline: HinfController with rho = inf (weight r/2 on u, Q on e).

    on_infeasible: "error" or "hold" (raising rho means nothing at rho = inf).
    """

    def __init__(
        self,
        *,
        model: Model,
        r: float,
        q: Sequence[float],
        feedforward: bool = True,
        on_infeasible: Literal["error", "hold"] = "hold",
        solver: Method = "fast",
        u_min: Sequence[float] | None = None,
        u_max: Sequence[float] | None = None,
        feedforward_lead: float = 0.0,
    ) -> None:
        if on_infeasible not in ("error", "hold"):
            raise ValueError(f"on_infeasible must be error|hold for LQR, got {on_infeasible!r}")
        super().__init__(
            model=model,
            r=r,
            rho=math.inf,
            q=q,
            feedforward=feedforward,
            on_infeasible=on_infeasible,
            solver=solver,
            u_min=u_min,
            u_max=u_max,
            feedforward_lead=feedforward_lead,
        )


def _bound(name: str, b: Sequence[float], m: int) -> FloatArray:
    a = np.asarray(b, dtype=np.float64)
    if a.shape != (m,):
        raise ValueError(f"{name} must have {m} entries, got {list(b)}")
    return a
