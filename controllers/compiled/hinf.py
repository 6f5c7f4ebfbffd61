"""Compiled twin of the H-infinity / LQR control step of controllers/hinf.py.

One kernel call does what `HinfController.__call__` does between its inputs and its
output: the Jacobians at (x(t), u(t - Ts)) (eqs. 7.12-7.13), the Riccati solve of eq. 7.102
(controllers/compiled/riccati.py) with the controller's on_infeasible policy (hold, or
raise rho to rho_margin times the smallest feasible rho), and u = u_ref - (1/r) B'P e
(eq. 7.27 with feedforward), clipped to the bounds.

A step whose outcome the Python controller reports by raising (on_infeasible "error", no P
to hold at the first step) or decides by a Newton solve from the previous P (the Schur form
failed) is handed to the Python `HinfController` code, so the exception, its message and
the P are the reference implementation's.
"""

from __future__ import annotations

import math
import time

import numpy as np

from unimoto.controllers.base import StepInfo
from unimoto.controllers.compiled import riccati as cr
from unimoto.controllers.hinf import HinfController, LqrController
from unimoto.models.base import FloatArray, Reference
from unimoto.models.belief import Belief
from unimoto.models import vehicles
from unimoto.models.compiled.jit import njit

DONE = 0  # the kernel's result stands
DELEGATE = 1  # the Python controller decides this step

POLICY = {"error": 0, "hold": 1, "raise_rho": 2}


@njit
def step(
    code: int,
    prm: FloatArray,
    angles: np.ndarray,
    x: FloatArray,
    u_prev: FloatArray,
    x_ref: FloatArray,
    u_ref: FloatArray,
    feedforward: bool,
    Q: FloatArray,
    r: float,
    rho: float,
    policy: int,
    rho_margin: float,
    have_P: bool,
    P_prev: FloatArray,
    rho_prev: float,
    u_min: FloatArray,
    u_max: FloatArray,
    rules: int,
) -> tuple[int, FloatArray, FloatArray, float, bool, FloatArray, FloatArray]:
    """(outcome, u (m,), P (n x n), rho used, feasible at the configured rho, A, B)."""
    A, B = vehicles.jacobians(code, prm, x, u_prev)  # eqs. 7.12-7.13
    status, P = cr.solve(A, B, Q, r, rho, 1e-9, rules)
    rho_used = rho
    feasible = True
    if status == cr.SCHUR_FAILED and have_P:
        return DELEGATE, u_prev, P, rho, False, A, B
    if status != cr.OK:
        feasible = False
        if policy == 0:
            return DELEGATE, u_prev, P, rho, False, A, B
        solved = False
        if policy == 2 and rho != math.inf:
            found, h = cr.min_rho(A, B, Q, r, rho, max(1e3, 10.0 * rho), 1e-3, rules)
            if found:
                rho_i = rho_margin * h
                status, P = cr.solve(A, B, Q, r, rho_i, 1e-9, rules)
                if status == cr.SCHUR_FAILED and have_P:
                    return DELEGATE, u_prev, P, rho, False, A, B
                if status == cr.OK:
                    rho_used = rho_i
                    solved = True
        if not solved:
            if not have_P:
                return DELEGATE, u_prev, P, rho, False, A, B
            P = P_prev
            rho_used = rho_prev
    e = x - x_ref
    for i in range(len(e)):
        if angles[i]:
            e[i] = vehicles.wrap(e[i])
    u = -(1.0 / r) * (B.T @ (P @ e))  # eq. 7.27
    if feedforward:
        u = u + u_ref
    for i in range(len(u)):  # np.clip with bounds (+-inf where none)
        u[i] = min(max(u[i], u_min[i]), u_max[i])
    return DONE, u, P, rho_used, feasible, A, B


class _Compiled:
    """The compiled __call__ shared by the H-infinity and the LQR controller."""

    _code: int
    _prm: FloatArray
    _angles: np.ndarray
    _lo: FloatArray
    _hi: FloatArray

    def _prepare(self: HinfController) -> None:  # type: ignore[misc]
        enc = vehicles.encode(self.model)
        if enc is None or self.L is not None or self.solver != "fast":
            raise ValueError("no compiled step for this model, L or solver")
        self._code, self._prm = enc  # type: ignore[attr-defined]
        m = self.model.m
        self._angles = vehicles.angle_flags(enc[0])  # type: ignore[attr-defined]
        self._lo = np.full(m, -np.inf) if self.u_min is None else self.u_min  # type: ignore[attr-defined]
        self._hi = np.full(m, np.inf) if self.u_max is None else self.u_max  # type: ignore[attr-defined]

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        ctl: HinfController = self  # type: ignore[assignment]
        x = np.ascontiguousarray(belief.x, dtype=np.float64)
        x_ref = np.asarray(ref.state(t), dtype=np.float64)
        ff = ctl.feedforward
        u_ref = np.asarray(ref.input(t + ctl.feedforward_lead), dtype=np.float64) if ff else x_ref
        have_P = ctl._P is not None
        P_prev = ctl._P if ctl._P is not None else ctl.Q
        t0 = time.perf_counter()
        outcome, u, P, rho_used, feasible, A, B = step(
            self._code, self._prm, self._angles, x, ctl._u_prev, x_ref, u_ref, ff, ctl.Q,
            ctl.r, ctl.rho, POLICY[ctl.on_infeasible], ctl.rho_margin, have_P, P_prev,
            ctl._rho_P, self._lo, self._hi, cr.RULES,
        )  # fmt: skip
        us = (time.perf_counter() - t0) * 1e6
        if outcome == DELEGATE:
            return HinfController.__call__(ctl, t, belief, ref)
        ctl._steps.append((us, feasible, rho_used))
        ctl._P, ctl._rho_P = P, rho_used
        ctl._u_prev = u
        ctl._info = StepInfo(rho_used=rho_used, feasible=feasible, solve_us=us, P=P, A=A, B=B)
        return u  # type: ignore[no-any-return]


class CompiledHinfController(_Compiled, HinfController):
    """`HinfController` with its step compiled (same options; solver "fast", L = I only).

    solve_us (StepInfo, the metrics' median) is the time of the whole compiled step:
    Jacobians, Riccati solve and control law.
    """

    def __init__(self, **kwargs: object) -> None:
        HinfController.__init__(self, **kwargs)  # type: ignore[arg-type]
        self._prepare()


class CompiledLqrController(_Compiled, LqrController):
    """`LqrController` with its step compiled."""

    def __init__(self, **kwargs: object) -> None:
        LqrController.__init__(self, **kwargs)  # type: ignore[arg-type]
        self._prepare()
