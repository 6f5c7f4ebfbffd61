"""The nonlinear H-infinity controller (Sects. 7.2.4 and 7.4.4) and its LQR special case.

At every control step the model is linearized at the operating point
(x(t), u(t - Ts)) (eqs. 7.12-7.13), the Riccati equation 7.102 is solved (see
controllers/riccati.py), and

    u = u_ref(t) - (1/r) B'P e,   e = x - x_ref (angles wrapped)       (7.27 + feedforward)

or, with feedforward=False, the seed's literal law u = -(1/r) B'P e (7.27 / 7.103),
which leaves a steady error on a moving reference (docs/mathematics.md). The same
object serves any `Model` (unicycle n = 3, motorcycle n = 7, L = I_n as in the
seed). rho = inf is LQR (`LqrController`).

One source: the step is the kernel `step` (built-in models: Jacobians inside) or
`control` (a Python model: A, B and e given), which decides every case itself: the
solve at the configured rho (Newton from the previous P where the Schur form fails),
the on_infeasible policy (error, hold, raise_rho), no P to hold at the first step, the
feedforward and the clip to the bounds. The parameters and the state (u(t - Ts), the
last P, its rho) live in a `HinfRecord`; a step returns a `HinfStep` whose status
(DONE, REFUSED, NO_P_TO_HOLD) the class turns into the exceptions of `_REFUSALS`. The
"scipy" solver (the side-by-side baseline) stays a Python branch with the same policy.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from unimoto.controllers import riccati
from unimoto.controllers.base import StepInfo
from unimoto.controllers.riccati import Method, min_rho, solve_hinf_are
from unimoto.models import vehicles
from unimoto.models.base import FloatArray, Model, Reference
from unimoto.models.belief import Belief
from unimoto.models.errors import RiccatiInfeasible
from unimoto.models.kernel import Backend, Entry, kernel

OnInfeasible = Literal["error", "hold", "raise_rho"]

# on_infeasible, as the kernels take it.
ERROR, HOLD, RAISE_RHO = 0, 1, 2
POLICY = {"error": ERROR, "hold": HOLD, "raise_rho": RAISE_RHO}

# The status of a step (`HinfStep.status`).
DONE = 0  # u decided
REFUSED = 1  # on_infeasible "error" and the configured rho refused (check, fig: why)
NO_P_TO_HOLD = 2  # infeasible at the first step and no P to hold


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


class HinfRecord(NamedTuple):
    """The H-infinity / LQR controller as its kernels take it: parameters, then state.

    code, prm: the model's kernel code and parameters (models/vehicles.py; code -1: a
      Python model, whose A, B and e the caller gives to `control`).
    angles: (n,) bool, the angle states (wrapped in e).
    Q: (n x n) state weight; L: (n x q) disturbance input, unread where identity_L.
    r, rho: control weight and attenuation (inf: LQR); policy: ERROR, HOLD or RAISE_RHO;
    rho_margin: factor on min_rho for RAISE_RHO; method: riccati.FAST or NEWTON; tol: the
      residual bound of the solve.
    feedforward: add u_ref; bounded: clip to [u_min, u_max] ((m,), +-inf where none).
    State (arrays updated in place): u_prev (m,) u(t - Ts); P (n x n) the last P used;
    have_P (1,) bool, whether there is one; rho_P (1,) the rho it was solved at.
    """

    code: int
    prm: FloatArray
    angles: np.ndarray
    Q: FloatArray
    L: FloatArray
    identity_L: bool
    r: float
    rho: float
    policy: int
    rho_margin: float
    method: int
    tol: float
    feedforward: bool
    bounded: bool
    u_min: FloatArray
    u_max: FloatArray
    u_prev: FloatArray
    P: FloatArray
    have_P: np.ndarray
    rho_P: FloatArray


class HinfStep(NamedTuple):
    """What a step decided.

    status: DONE, REFUSED or NO_P_TO_HOLD; u (m,): the input (DONE); P (n x n): the P
    used; A (n x n), B (n x m): the linearization; rho_used: the rho of P; feasible: the
    configured rho had a solution; check, fig: the Riccati refusal (riccati's code and
    figures) of a REFUSED step.
    """

    status: int
    u: FloatArray
    P: FloatArray
    A: FloatArray
    B: FloatArray
    rho_used: float
    feasible: bool
    check: int
    fig: FloatArray


def make_record(
    *,
    code: int,
    prm: FloatArray,
    angles: np.ndarray,
    Q: FloatArray,
    L: FloatArray | None,
    r: float,
    rho: float,
    policy: int,
    rho_margin: float,
    method: int,
    feedforward: bool,
    u_min: FloatArray | None,
    u_max: FloatArray | None,
    u0: FloatArray,
) -> HinfRecord:
    """A record at the start of a run (u_prev = u0, no P), with the kernels' types."""
    f64 = np.float64
    n, m = Q.shape[0], len(u0)
    Lm, identity = (np.zeros((n, 0)), True) if L is None else (np.ascontiguousarray(L, f64), False)
    return HinfRecord(
        code=int(code),
        prm=np.ascontiguousarray(prm, f64),
        angles=np.ascontiguousarray(angles, np.bool_),
        Q=np.ascontiguousarray(Q, f64),
        L=Lm,
        identity_L=identity,
        r=float(r),
        rho=float(rho),
        policy=int(policy),
        rho_margin=float(rho_margin),
        method=int(method),
        tol=riccati.TOL,
        feedforward=bool(feedforward),
        bounded=u_min is not None or u_max is not None,
        u_min=np.full(m, -np.inf) if u_min is None else np.array(u_min, f64),
        u_max=np.full(m, np.inf) if u_max is None else np.array(u_max, f64),
        u_prev=np.array(u0, dtype=f64),
        P=np.zeros((n, n)),
        have_P=np.zeros(1, dtype=np.bool_),
        rho_P=np.full(1, np.nan),
    )


@kernel
def law(B: FloatArray, P: FloatArray, e: FloatArray, r: float) -> FloatArray:
    """Eq. 7.27: u = -(1/r) B'P e (m,). B: (n x m); P: (n x n); e: (n,) error x - x_ref."""
    return -(1.0 / r) * (B.T @ (P @ e))


@kernel
def act(
    rec: HinfRecord, B: FloatArray, P: FloatArray, e: FloatArray, u_ref: FloatArray, rho: float
) -> FloatArray:
    """The input from the decided P (solved at rho): eq. 7.27, the feedforward u_ref (m,),
    the clip to the bounds (nan kept, as np.clip); the record's state takes u, P and rho."""
    u = law(B, P, e, rec.r)
    if rec.feedforward:
        u = u + u_ref
    if rec.bounded:
        for i in range(len(u)):
            if u[i] < rec.u_min[i]:
                u[i] = rec.u_min[i]
            if u[i] > rec.u_max[i]:
                u[i] = rec.u_max[i]
    rec.u_prev[:] = u
    rec.P[:, :] = P
    rec.have_P[0] = True
    rec.rho_P[0] = rho
    return u


@kernel
def control(
    rec: HinfRecord, A: FloatArray, B: FloatArray, e: FloatArray, u_ref: FloatArray
) -> HinfStep:
    """One step at the linearization (A (n x n), B (n x m)) with error e (n,), feedforward
    u_ref (m,): solve eq. 7.102 at rec.rho (warm start: the last P), else the policy:
    REFUSED (error); RAISE_RHO: rho_margin times the smallest feasible rho here (bracketed
    from rec.rho), else hold; HOLD: the last P at its rho, NO_P_TO_HOLD where there is none.
    """
    have = rec.have_P[0]
    code, P, _res, _k, _how, fig = riccati.solve_hinf(
        A, B, rec.Q, rec.r, rec.rho, rec.L, rec.identity_L, rec.P, have, rec.method, rec.tol
    )
    rho_used = rec.rho
    feasible = True
    if code != riccati.OK:
        feasible = False
        if rec.policy == ERROR:
            return HinfStep(REFUSED, rec.u_prev.copy(), P, A, B, math.nan, False, code, fig)
        solved = False
        if rec.policy == RAISE_RHO and rec.rho != math.inf:
            # rec.rho is infeasible here, so it brackets rho* from below.
            found, h, _f = riccati.min_rho_kernel(
                A, B, rec.Q, rec.r, rec.L, rec.identity_L, rec.rho, max(1e3, 10.0 * rec.rho),
                1e-3,
            )  # fmt: skip
            if found == riccati.OK:
                rho_i = rec.rho_margin * h
                code_i, P_i, _r, _k, _h, _f = riccati.solve_hinf(
                    A, B, rec.Q, rec.r, rho_i, rec.L, rec.identity_L, rec.P, have, rec.method,
                    rec.tol,
                )  # fmt: skip
                if code_i == riccati.OK:
                    P = P_i
                    rho_used = rho_i
                    solved = True
        if not solved:  # even LQR is infeasible here, or the policy holds
            if not have:
                return HinfStep(
                    NO_P_TO_HOLD, rec.u_prev.copy(), P, A, B, math.nan, False, code, fig
                )
            P = rec.P.copy()
            rho_used = rec.rho_P[0]
    u = act(rec, B, P, e, u_ref, rho_used)
    return HinfStep(DONE, u, P, A, B, rho_used, feasible, riccati.OK, fig)


@kernel
def step(rec: HinfRecord, x: FloatArray, x_ref: FloatArray, u_ref: FloatArray) -> HinfStep:
    """The step of a built-in model (rec.code >= 0) at the estimate x (n,) on the reference
    x_ref (n,), u_ref (m,): A, B at (x(t), u(t - Ts)) (eqs. 7.12-7.13), e = x - x_ref with
    angles wrapped, then `control`."""
    A, B = vehicles.jacobians(rec.code, rec.prm, x, rec.u_prev)
    e = x - x_ref
    for i in range(len(e)):
        if rec.angles[i]:
            e[i] = vehicles.wrap(e[i])
    return control(rec, A, B, e, u_ref)


STEP = Entry(step)
CONTROL = Entry(control)


def hinf_input(
    B: FloatArray, P: FloatArray, e: FloatArray, *, r: float, u_ref: FloatArray | None
) -> FloatArray:
    """Eq. 7.27: u = -(1/r) B'P e, plus the feedforward u_ref (m,) when given.

    B: (n x m); P: (n x n); e: (n,) tracking error x - x_ref.
    """
    u = law(np.asarray(B), np.asarray(P), np.asarray(e), float(r))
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
      feedforward_lead: u_ref is taken at t + feedforward_lead [s].
      backend: where the step's kernels run ("compiled" or "interpreted").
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
        backend: Backend = "compiled",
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
        if backend not in ("compiled", "interpreted"):
            raise ValueError(f"backend must be compiled|interpreted, got {backend!r}")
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
        self.backend: Backend = backend
        self.reset(np.zeros(m))

    def reset(self, u0: FloatArray) -> None:
        """Start a run: u0 (m,) is u(t - Ts) for the first linearization; statistics cleared.

        u0 should move the model (e.g. the reference's u_ref(0)): the unicycle at
        v = 0 is not stabilizable, so no Riccati solution exists there.
        """
        model = self.model
        flags = np.zeros(model.n, dtype=np.bool_)
        flags[list(model.angle_states)] = True
        self.record = make_record(
            code=model.code,
            prm=model.prm,
            angles=flags,
            Q=self.Q,
            L=self.L,
            r=self.r,
            rho=self.rho,
            policy=POLICY[self.on_infeasible],
            rho_margin=self.rho_margin,
            method=riccati.NEWTON if self.solver == "newton" else riccati.FAST,
            feedforward=self.feedforward,
            u_min=self.u_min,
            u_max=self.u_max,
            u0=u0,
        )
        self._info = StepInfo()
        # Per step: solve time [us], feasible at the configured rho, rho used (the stats).
        self._steps: list[tuple[float, bool, float]] = []

    @property
    def info(self) -> StepInfo:
        return self._info

    @property
    def P(self) -> FloatArray | None:
        """The P (n x n) used at the last step (None before the first)."""
        return self.record.P.copy() if self.record.have_P[0] else None

    def stats(self) -> RiccatiStats:
        """What this controller's solves did since its reset."""
        us, feasible, rho = zip(*self._steps, strict=True) if self._steps else ((), (), ())
        return riccati_stats(us, feasible, rho)

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        f64 = np.float64
        x = np.ascontiguousarray(belief.x, dtype=f64)
        x_ref = np.ascontiguousarray(ref.state(t), dtype=f64)
        if self.feedforward:
            u_ref = np.ascontiguousarray(ref.input(t + self.feedforward_lead), dtype=f64)
        else:
            u_ref = np.zeros(self.model.m)
        rec = self.record
        t0 = time.perf_counter()
        if self.solver == "scipy":
            try:
                out = self._scipy_step(x, x_ref, u_ref)
            except RiccatiInfeasible:
                self._steps.append(((time.perf_counter() - t0) * 1e6, False, math.nan))
                raise
        elif rec.code >= 0:
            out = STEP.run(self.backend)(rec, x, x_ref, u_ref)
        else:  # a Python model: its Jacobians (eqs. 7.12-7.13) and error here
            A, B = self.model.jacobians(x, rec.u_prev)
            e = np.ascontiguousarray(self.model.error(x, x_ref), dtype=f64)
            A, B = np.ascontiguousarray(A, dtype=f64), np.ascontiguousarray(B, dtype=f64)
            out = CONTROL.run(self.backend)(rec, A, B, e, u_ref)
        us = (time.perf_counter() - t0) * 1e6
        if out.status != DONE:
            self._steps.append((us, False, math.nan))
            raise _REFUSALS[out.status](self, out)
        self._steps.append((us, bool(out.feasible), float(out.rho_used)))
        self._info = StepInfo(
            rho_used=float(out.rho_used),
            feasible=bool(out.feasible),
            solve_us=us,
            P=out.P,
            A=out.A,
            B=out.B,
        )
        return out.u

    def _scipy_step(self, x: FloatArray, x_ref: FloatArray, u_ref: FloatArray) -> HinfStep:
        """The step with scipy's solver (the baseline, Python only): the kernel's policy,
        written with the Python API; the law is the kernels' (`act`)."""
        rec, model = self.record, self.model
        A, B = model.jacobians(x, rec.u_prev)  # eqs. 7.12-7.13 at (x(t), u(t - Ts))
        e = np.ascontiguousarray(model.error(x, x_ref), dtype=np.float64)
        kw = dict(r=self.r, L=self.L, method="scipy", backend=self.backend)
        P, rho_used, feasible = None, self.rho, True
        try:
            P = solve_hinf_are(A, B, self.Q, rho=self.rho, **kw).P  # type: ignore[arg-type]
        except RiccatiInfeasible:
            feasible = False
            if self.on_infeasible == "error":
                raise
        if P is None and self.on_infeasible == "raise_rho" and math.isfinite(self.rho):
            try:
                rho_i = self.rho_margin * min_rho(
                    A, B, self.Q, r=self.r, L=self.L, lo=self.rho, hi=max(1e3, 10.0 * self.rho),
                    backend=self.backend,
                )  # fmt: skip
                P = solve_hinf_are(A, B, self.Q, rho=rho_i, **kw).P  # type: ignore[arg-type]
                rho_used = rho_i
            except RiccatiInfeasible:
                pass  # even LQR is infeasible here: hold
        if P is None:
            if not rec.have_P[0]:
                return HinfStep(NO_P_TO_HOLD, u_ref, A, A, B, math.nan, False, 0, np.zeros(0))
            P, rho_used = rec.P.copy(), float(rec.rho_P[0])
        u = act(rec, B, P, e, u_ref, rho_used)
        return HinfStep(DONE, u, P, A, B, rho_used, feasible, riccati.OK, np.zeros(0))


def _refused(ctl: HinfController, out: HinfStep) -> RiccatiInfeasible:
    return riccati.refusal(ctl.rho, int(out.check), out.fig, ctl.model.n)


def _no_p_to_hold(ctl: HinfController, out: HinfStep) -> RiccatiInfeasible:
    return RiccatiInfeasible(ctl.rho, "infeasible at the first step: no P to hold")


# A step's status -> the exception the controller raises (one table).
_REFUSALS = {REFUSED: _refused, NO_P_TO_HOLD: _no_p_to_hold}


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
        backend: Backend = "compiled",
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
            backend=backend,
        )


def _bound(name: str, b: Sequence[float], m: int) -> FloatArray:
    a = np.asarray(b, dtype=np.float64)
    if a.shape != (m,):
        raise ValueError(f"{name} must have {m} entries, got {list(b)}")
    return a
