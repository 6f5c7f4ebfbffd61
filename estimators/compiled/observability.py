"""Compiled twin of the observability rank test (estimators/observability.py).

`unobservable` builds O = [C; C A; ...; C A^(n-1)] from the scaled A and C, takes its SVD,
and flags each state whose unit vector lies farther than sqrt(tol) from the row space, as
`observability.unobservable_states` does, with the model linearized at (x, u) inside.
"""

from __future__ import annotations

import numpy as np

from unimoto.models.base import FloatArray
from unimoto.models import vehicles
from unimoto.models.compiled.jit import njit


@njit
def unobservable_states(A: FloatArray, C: FloatArray, tol: float) -> np.ndarray:
    """(n,) bool, True for the states outside the observable row space (C (k x n), k >= 1)."""
    n = A.shape[0]
    k = C.shape[0]
    out = np.ones(n, dtype=np.bool_)
    if k == 0 or not np.any(C != 0.0):
        return out
    scale = max(1.0, np.max(np.sum(np.abs(A), axis=1)))  # the infinity norm of A
    As = A / scale
    Cs = C / max(np.max(np.abs(C)), 1e-300)
    O = np.empty((n * k, n))
    block = Cs.copy()
    O[:k] = block
    for j in range(1, n):
        block = block @ As
        O[j * k : (j + 1) * k] = block
    _, sv, Vt = np.linalg.svd(O, full_matrices=False)
    top = sv[0] if len(sv) else 1.0
    thresh = tol * max(1.0, top)
    root = np.sqrt(tol)
    for i in range(n):
        inside = 0.0
        for j in range(len(sv)):
            if sv[j] > thresh:
                inside += Vt[j, i] ** 2
        d = np.sqrt(max(1.0 - inside, 0.0))
        out[i] = d > root
    return out


@njit
def unobservable_at(
    code: int, prm: FloatArray, x: FloatArray, u: FloatArray, C: FloatArray, tol: float
) -> np.ndarray:
    """`unobservable_states` of the model `code` linearized at (x, u)."""
    A, _ = vehicles.jacobians(code, prm, x, u)
    return unobservable_states(A, C, tol)
