"""The argument checks every filter of this package makes at its boundary (Python).

The filters' kernels (estimators/propagation.py, ekf.py, hinf_kf.py) take checked arrays;
these functions check what a caller hands the filter objects and raise EstimatorError with
the message the filters have always given.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unimoto.models import vehicles
from unimoto.models.base import FloatArray, Model
from unimoto.models.errors import EstimatorError
from unimoto.models.kernel import BACKENDS, Backend

DEFAULT_PROCESS_VAR = 0.1  # per second: 1e-3 per step at 100 Hz, the seed's sigma^2 (eq. 7.63 text)


def check_process_var(process_var: float | Sequence[float] | FloatArray, n: int) -> FloatArray:
    """process_var as an (n,) array; raise EstimatorError unless finite and >= 0."""
    q = np.asarray(process_var, dtype=np.float64)
    if q.ndim > 1 or (q.ndim == 1 and q.shape != (n,)):
        raise EstimatorError(f"process_var must be a float or have shape ({n},), got {q.shape}")
    q = np.broadcast_to(q, (n,)).copy()
    if not np.all(np.isfinite(q)) or np.any(q < 0.0):
        raise EstimatorError(f"process_var must be finite and >= 0, got {q}")
    return q


def check_meas_std(meas_std: Sequence[float] | FloatArray, n: int) -> FloatArray:
    """meas_std as an (n,) float array (entries of unmeasured states are not used)."""
    s = np.asarray(meas_std, dtype=np.float64)
    if s.shape != (n,):
        raise EstimatorError(f"meas_std must have shape ({n},) (one per state), got {s.shape}")
    return s.copy()


def check_idx(
    idx: Sequence[int] | FloatArray, z: Sequence[float] | FloatArray, n: int
) -> tuple[np.ndarray, FloatArray]:
    """Validate measured indices idx (k,) and measurements z (k,); return them as arrays
    (idx as int64, z as contiguous float64)."""
    i = np.asarray(idx)
    zz = np.ascontiguousarray(np.asarray(z, dtype=np.float64).reshape(-1))
    if i.size == 0:
        return np.zeros(0, dtype=np.int64), zz[:0]
    if i.ndim != 1 or not np.all(np.equal(np.mod(i, 1), 0)):
        raise EstimatorError(f"idx must be a 1-D array of state indices, got {idx!r}")
    i = i.astype(np.int64)
    if np.any(i < 0) or np.any(i >= n) or len(set(i.tolist())) != i.size:
        raise EstimatorError(f"idx must hold distinct state indices in [0, {n}), got {i.tolist()}")
    if zz.shape != i.shape:
        raise EstimatorError(f"z has shape {zz.shape} but idx names {i.size} states")
    return i, zz


def bad_meas_std(
    meas_std: FloatArray, idx: np.ndarray, state_names: Sequence[str]
) -> EstimatorError:
    """The error of a measured state whose meas_std is not finite and > 0."""
    s = meas_std[idx]
    bad = [state_names[i] for i, si in zip(idx, s, strict=True) if not (np.isfinite(si) and si > 0)]
    return EstimatorError(f"meas_std must be finite and > 0 for measured states: {bad}")


def check_measured_std(meas_std: FloatArray, idx: np.ndarray, state_names: Sequence[str]) -> None:
    """Raise EstimatorError unless meas_std is finite and > 0 at every measured state."""
    s = meas_std[idx]
    if not np.all(np.isfinite(s) & (s > 0)):
        raise bad_meas_std(meas_std, idx, state_names)


def angle_mask(model: Model) -> np.ndarray:
    """(n,) bool, True for the model's angle states."""
    mask = np.zeros(model.n, dtype=bool)
    mask[list(model.angle_states)] = True
    return mask


def check_belief_init(x0: FloatArray, P0: FloatArray, n: int) -> tuple[FloatArray, FloatArray]:
    """x0 (n,), P0 (n x n) as float arrays; raise EstimatorError on wrong shapes / non-finite."""
    x = np.array(x0, dtype=np.float64).reshape(-1)
    P = np.array(P0, dtype=np.float64)
    if x.shape != (n,) or P.shape != (n, n):
        raise EstimatorError(f"reset needs x0 ({n},) and P0 ({n}x{n}), got {x.shape}, {P.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
        raise EstimatorError("reset: x0 and P0 must be finite")
    return x, P


def kernel_model(model: Model, what: str) -> tuple[int, FloatArray]:
    """(code, prm) of a built-in model (models/vehicles.py); EstimatorError for a model
    without kernels, which a filter that runs on kernels cannot propagate."""
    enc = vehicles.encode(model)
    if enc is None:
        raise EstimatorError(
            f"{what} runs on the kernels of a built-in model (models/vehicles.py); "
            f"the model {model.name!r} has none"
        )
    return enc[0], np.ascontiguousarray(enc[1], dtype=np.float64)


def check_backend(backend: str) -> Backend:
    """backend as a Backend; EstimatorError for another name."""
    if backend not in BACKENDS:
        raise EstimatorError(f"backend must be one of {BACKENDS}, got {backend!r}")
    return backend  # type: ignore[return-value]
