"""Local observability of a linearized model: which states the measurements cannot see.

For x_dot = A x, y = C x the observable subspace is the row space of
O = [C; C A; ...; C A^(n-1)]. A state is unobservable when its unit vector e_i is not in
that row space (no linear combination of the outputs and their derivatives recovers it).
The test is the same for the continuous A and the discrete I + dt A (same Krylov space).
docs/mathematics.md: the motorcycle with only (x, y) measured cannot see phi and phi_dot.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unimoto.models.base import FloatArray, Model
from unimoto.models.errors import EstimatorError


def observability_matrix(A: FloatArray, C: FloatArray) -> FloatArray:
    """O (n k x n) = [C; C A; ...; C A^(n-1)] for A (n x n), C (k x n)."""
    A = np.asarray(A, dtype=np.float64)
    C = np.atleast_2d(np.asarray(C, dtype=np.float64))
    n = A.shape[0]
    if A.shape != (n, n) or C.shape[1] != n:
        raise ValueError(f"A must be n x n and C k x n, got {A.shape} and {C.shape}")
    blocks = [C]
    for _ in range(n - 1):
        blocks.append(blocks[-1] @ A)
    return np.vstack(blocks)


def observable_basis(A: FloatArray, C: FloatArray, *, tol: float = 1e-9) -> FloatArray:
    """Orthonormal basis (n x r) of the row space of O; r is the rank of O.

    O is built from A / max(1, |A|) (the same row space, without the badly scaled
    powers A^k), and its right singular vectors with singular values above
    tol * max(1, s_max) span the row space. One SVD of an (n k x n) matrix: this
    runs at every control step.
    """
    A = np.asarray(A, dtype=np.float64)
    C = np.atleast_2d(np.asarray(C, dtype=np.float64))
    scale = max(1.0, float(np.abs(A).sum(axis=1).max()))  # the infinity norm of A
    O = observability_matrix(A / scale, C / max(float(np.abs(C).max()), 1e-300))
    _, sv, Vt = np.linalg.svd(O, full_matrices=False)
    keep = sv > tol * max(1.0, float(sv[0]) if len(sv) else 1.0)
    return np.asarray(Vt[keep].T)


def unobservable_states(
    A: FloatArray, C: FloatArray, state_names: Sequence[str], *, tol: float = 1e-9
) -> tuple[str, ...]:
    """Names of the states whose unit vectors lie outside the row space of O.

    A (n x n), C (k x n), state_names (n,). e_i is outside the row space when its distance
    to it, sqrt(1 - |V' e_i|^2) with V = observable_basis(A, C), exceeds sqrt(tol).
    An empty C observes nothing.
    """
    n = len(state_names)
    C = np.asarray(C, dtype=np.float64).reshape(-1, n)
    if C.shape[0] == 0 or not np.any(C):
        return tuple(state_names)
    V = observable_basis(A, C, tol=tol)
    inside = np.sum(V**2, axis=1)  # |V' e_i|^2 per state
    distance = np.sqrt(np.clip(1.0 - inside, 0.0, None))
    return tuple(name for name, d in zip(state_names, distance, strict=True) if d > np.sqrt(tol))


def unobservable_measured(
    model: Model, x: FloatArray, u: FloatArray, measured: Sequence[str], *, tol: float = 1e-9
) -> tuple[str, ...]:
    """unobservable_states of model linearized at (x (n,), u (m,)) with `measured` states."""
    unknown = [name for name in measured if name not in model.state_names]
    if unknown:
        raise EstimatorError(f"{model.name} has no state {unknown}; states: {model.state_names}")
    A, _ = model.jacobians(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64))
    C = np.eye(model.n)[[model.index(name) for name in measured]]
    return unobservable_states(A, C, model.state_names, tol=tol)
