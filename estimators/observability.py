"""Local observability of a linearized model: which states the measurements cannot see.

For x_dot = A x, y = C x the observable subspace is the row space of
O = [C; C A; ...; C A^(n-1)]. A state is unobservable when its unit vector e_i is not in
that row space (no linear combination of the outputs and their derivatives recovers it).
The test is the same for the continuous A and the discrete I + dt A (same Krylov space).
docs/mathematics.md: the motorcycle with only (x, y) measured cannot see phi and phi_dot.

The rank test is one kernel (`unobservable`; `unobservable_at` linearizes a built-in model
first); the Python functions below check their arguments and run the kernels, as written
by default (`backend="interpreted"`: numpy's SVD) or compiled (numba's SVD, the same
LAPACK routine dgesdd; the verdicts agree: tests/test_observability.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unimoto.models import vehicles
from unimoto.models.base import FloatArray, Model
from unimoto.models.errors import EstimatorError
from unimoto.models.kernel import Backend, entry, kernel

TOL = 1e-9  # the default tolerance of the rank test


# --------------------------------------------------------------------------- the kernels


@kernel
def krylov(A: FloatArray, C: FloatArray) -> FloatArray:
    """O (n k x n) = [C; C A; ...; C A^(n-1)] for A (n x n), C (k x n)."""
    n = A.shape[0]
    k = C.shape[0]
    O = np.empty((n * k, n))
    block = C.copy()
    O[:k] = block
    for j in range(1, n):
        block = block @ A
        O[j * k : (j + 1) * k] = block
    return O


@kernel
def observable_svd(A: FloatArray, C: FloatArray, tol: float) -> tuple[FloatArray, np.ndarray]:
    """(Vt (r0 x n), keep (r0,)): the right singular vectors of O built from the scaled
    A / max(1, |A|_inf) and C / max|C| (the same row space, without the badly scaled powers
    A^k), and which of them span the row space (singular value > tol max(1, s_max))."""
    scale = max(1.0, np.max(np.sum(np.abs(A), axis=1)))  # the infinity norm of A
    O = krylov(A / scale, C / max(np.max(np.abs(C)), 1e-300))
    _, sv, Vt = np.linalg.svd(O, full_matrices=False)
    top = sv[0] if len(sv) else 1.0
    return Vt, sv > tol * max(1.0, top)


@kernel
def unobservable(A: FloatArray, C: FloatArray, tol: float) -> np.ndarray:
    """(n,) bool, True for the states outside the observable row space of (A (n x n),
    C (k x n)): the distance of e_i to it, sqrt(1 - |V' e_i|^2), exceeds sqrt(tol). An
    empty or zero C observes nothing."""
    n = A.shape[0]
    out = np.ones(n, dtype=np.bool_)
    if C.shape[0] == 0 or not np.any(C != 0.0):
        return out
    Vt, keep = observable_svd(A, C, tol)
    root = np.sqrt(tol)
    for i in range(n):
        inside = 0.0  # |V' e_i|^2
        for j in range(len(keep)):
            if keep[j]:
                inside += Vt[j, i] * Vt[j, i]
        out[i] = np.sqrt(max(1.0 - inside, 0.0)) > root
    return out


@kernel
def unobservable_at(
    code: int, prm: FloatArray, x: FloatArray, u: FloatArray, C: FloatArray, tol: float
) -> np.ndarray:
    """`unobservable` of the model `code` linearized at (x (n,), u (m,)), C (k x n)."""
    A, _ = vehicles.jacobians(code, prm, x, u)
    return unobservable(A, C, tol)


KRYLOV = entry(krylov)
SVD = entry(observable_svd)
UNOBSERVABLE = entry(unobservable)
UNOBSERVABLE_AT = entry(unobservable_at)


# --------------------------------------------------------------------------- the functions


def _pair(A: FloatArray, C: FloatArray) -> tuple[FloatArray, FloatArray]:
    A = np.ascontiguousarray(A, dtype=np.float64)
    C = np.ascontiguousarray(np.atleast_2d(np.asarray(C, dtype=np.float64)))
    n = A.shape[0]
    if A.shape != (n, n) or C.shape[1] != n:
        raise ValueError(f"A must be n x n and C k x n, got {A.shape} and {C.shape}")
    return A, C


def observability_matrix(
    A: FloatArray, C: FloatArray, *, backend: Backend = "interpreted"
) -> FloatArray:
    """O (n k x n) = [C; C A; ...; C A^(n-1)] for A (n x n), C (k x n)."""
    A, C = _pair(A, C)
    return np.asarray(KRYLOV.run(backend)(A, C))


def observable_basis(
    A: FloatArray, C: FloatArray, *, tol: float = TOL, backend: Backend = "interpreted"
) -> FloatArray:
    """Orthonormal basis (n x r) of the row space of O; r is the rank of O.

    O is built from A / max(1, |A|) (the same row space, without the badly scaled
    powers A^k), and its right singular vectors with singular values above
    tol * max(1, s_max) span the row space. One SVD of an (n k x n) matrix.
    """
    A, C = _pair(A, C)
    Vt, keep = SVD.run(backend)(A, C, float(tol))
    return np.asarray(Vt[keep].T)


def unobservable_states(
    A: FloatArray,
    C: FloatArray,
    state_names: Sequence[str],
    *,
    tol: float = TOL,
    backend: Backend = "interpreted",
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
    A, C = _pair(A, C)
    flags = UNOBSERVABLE.run(backend)(A, C, float(tol))
    return tuple(name for name, f in zip(state_names, flags, strict=True) if f)


def unobservable_measured(
    model: Model,
    x: FloatArray,
    u: FloatArray,
    measured: Sequence[str],
    *,
    tol: float = TOL,
    backend: Backend = "interpreted",
) -> tuple[str, ...]:
    """unobservable_states of model linearized at (x (n,), u (m,)) with `measured` states."""
    unknown = [name for name in measured if name not in model.state_names]
    if unknown:
        raise EstimatorError(f"{model.name} has no state {unknown}; states: {model.state_names}")
    A, _ = model.jacobians(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64))
    C = np.eye(model.n)[[model.index(name) for name in measured]]
    return unobservable_states(A, C, model.state_names, tol=tol, backend=backend)
