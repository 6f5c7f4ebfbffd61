"""Control effort and smoothness of a run's inputs.

The input u_k is held from t_k to t_k+1 (zero-order hold), so over the N - 1 held
intervals, per input i:

  integral of u_i^2:  sum_k u_i,k^2 (t_k+1 - t_k)                     [unit^2 s]
  RMS input rate:     sqrt(mean_k ((u_i,k+1 - u_i,k) / (t_k+1 - t_k))^2)  [unit/s]
  steps at a limit:   intervals with u_i,k within `tol` of u_min_i or u_max_i, or
                      flagged by the caller's `at_limit` mask (a plant limit that is
                      not a box on u, e.g. a wheel-speed range)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unimoto.models.base import FloatArray


@dataclass(frozen=True)
class Effort:
    """Per-input figures (each (m,)); `steps` is the number of held intervals.

    integral_u2 [unit^2 s], rms_rate [unit/s], at_limit: interval counts per input,
    at_limit_any: intervals with any input at a limit.
    """

    integral_u2: FloatArray
    rms_rate: FloatArray
    at_limit: np.ndarray
    at_limit_any: int
    steps: int


def effort(
    t: FloatArray,
    u: FloatArray,
    *,
    u_min: FloatArray | None = None,
    u_max: FloatArray | None = None,
    at_limit: np.ndarray | None = None,
    tol: float = 1e-9,
) -> Effort:
    """Effort of inputs u (N x m) held over the intervals of t (N,).

    u_min, u_max: optional (m,) box limits; at_limit: optional (N x m) or (N - 1 x m)
    bool mask from the plant. Intervals with a non-finite input are left out.
    """
    t = np.asarray(t, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    m = u.shape[1]
    if len(t) < 2:
        z = np.full(m, np.nan)
        return Effort(z, z.copy(), np.zeros(m, dtype=np.intp), 0, 0)
    h = np.diff(t)
    held = u[:-1]
    ok = np.all(np.isfinite(held), axis=1)
    integral = np.sum(held[ok] ** 2 * h[ok, None], axis=0)
    rate_ok = ok & np.all(np.isfinite(u[1:]), axis=1)
    rate = np.diff(u, axis=0)[rate_ok] / h[rate_ok, None]
    rms_rate = np.sqrt(np.mean(rate**2, axis=0)) if len(rate) else np.full(m, np.nan)
    hit = np.zeros(held.shape, dtype=bool)
    if u_min is not None:
        hit |= held <= np.asarray(u_min, dtype=np.float64) + tol
    if u_max is not None:
        hit |= held >= np.asarray(u_max, dtype=np.float64) - tol
    if at_limit is not None:
        mask = np.asarray(at_limit, dtype=bool)
        hit |= mask[: len(held)]
    hit &= ok[:, None]
    return Effort(
        integral_u2=np.asarray(integral),
        rms_rate=np.asarray(rms_rate),
        at_limit=hit.sum(axis=0).astype(np.intp),
        at_limit_any=int(np.count_nonzero(hit.any(axis=1))),
        steps=len(held),
    )
