"""The run's arrays as the pipeline's kernels write them: one record of views.

`Log` holds views of the `RunArrays` of a run (harness/output/arrays.py) that the stages
fill row by row, plus the reference rows the loop looks up once. An array a run does not
keep (no estimator, no Riccati controller, a plant without bodies or limits) is a view of
size 0 with the same number of dimensions, so every run has one record type.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from unimoto.harness.output.arrays import RunArrays
from unimoto.models.base import FloatArray


class Log(NamedTuple):
    """Views of the run's arrays, N = n_steps + 1 rows each (docs in RunArrays), and the
    reference rows: x_ref (N x n), u_ref (N x m), u_ff (N x m) the feedforward input at
    each step (u_ref at t_k + lead), flat (N x 6) the flat output's position, velocity and
    acceleration (flatness control)."""

    t: FloatArray
    x: FloatArray
    x_ref: FloatArray
    u: FloatArray
    u_ref: FloatArray
    u_ff: FloatArray
    flat: FloatArray
    vel: FloatArray
    rho_used: FloatArray
    solve_us: FloatArray
    feasible: np.ndarray
    singular: np.ndarray
    x_hat: FloatArray
    vel_hat: FloatArray
    P_hat: FloatArray
    x_prior: FloatArray
    P_prior: FloatArray
    z_meas: FloatArray
    P_ctrl: FloatArray
    A_lin: FloatArray
    B_lin: FloatArray
    at_limit: np.ndarray
    body_pos: FloatArray
    body_quat: FloatArray
    u_applied: FloatArray


def _or_empty(a: np.ndarray | None, ndim: int, dtype: type = np.float64) -> np.ndarray:
    return a if a is not None else np.zeros((0,) * ndim, dtype=dtype)


def log_of(a: RunArrays, u_ff: FloatArray, flat: FloatArray) -> Log:
    """The Log of the arrays a (x_ref and u_ref already filled)."""
    return Log(
        t=a.t,
        x=a.x,
        x_ref=a.x_ref,
        u=a.u,
        u_ref=a.u_ref,
        u_ff=np.ascontiguousarray(u_ff, dtype=np.float64),
        flat=np.ascontiguousarray(flat, dtype=np.float64),
        vel=a.vel,
        rho_used=a.rho_used,
        solve_us=a.solve_us,
        feasible=a.feasible,
        singular=a.singular,
        x_hat=_or_empty(a.x_hat, 2),
        vel_hat=_or_empty(a.vel_hat, 2),
        P_hat=_or_empty(a.P_hat, 3),
        x_prior=_or_empty(a.x_prior, 2),
        P_prior=_or_empty(a.P_prior, 3),
        z_meas=_or_empty(a.z_meas, 2),
        P_ctrl=_or_empty(a.P_ctrl, 3),
        A_lin=_or_empty(a.A_lin, 3),
        B_lin=_or_empty(a.B_lin, 3),
        at_limit=_or_empty(a.at_limit, 2, np.bool_),
        body_pos=_or_empty(a.body_pos, 3),
        body_quat=_or_empty(a.body_quat, 3),
        u_applied=_or_empty(a.u_applied, 2),
    )
