"""What a compiled filter's steps take besides the belief, made once instead of per step.

The Python filters build Q = diag(process_var) dt at every predict and check the measured
indices and build R = diag(meas_std[idx]^2) at every update (estimators/ekf.py). A
sensor set repeats a handful of index sets, so `FilterInputs` keeps Q per dt and the checked
indices and R per index set: the same arrays, computed by the same functions, once.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unimoto.estimators.ekf import check_idx, meas_noise, process_noise
from unimoto.models.base import FloatArray, Model
from unimoto.models import vehicles


class FilterInputs:
    """Q per time step and (indices, R) per measured index set, for one filter."""

    def __init__(
        self, process_var: FloatArray, meas_std: FloatArray, state_names: Sequence[str]
    ) -> None:
        self._pv, self._std, self._names = process_var, meas_std, tuple(state_names)
        self._Q: dict[float, FloatArray] = {}
        self._R: dict[bytes, tuple[np.ndarray, FloatArray]] = {}

    def Q(self, dt: float) -> FloatArray:
        """Q (n x n) over dt [s] (`ekf.process_noise`)."""
        Q = self._Q.get(dt)
        if Q is None:
            Q = self._Q[dt] = process_noise(self._pv, len(self._names), dt)
        return Q

    def measured(self, z: FloatArray, idx: FloatArray) -> tuple[np.ndarray, FloatArray, FloatArray]:
        """(indices (k,) as int64, z (k,), R (k x k)), checked as `ekf.check_idx` and
        `ekf.meas_noise` check them (their errors for a bad index set or noise)."""
        a = np.asarray(idx)
        key = a.dtype.str.encode() + a.tobytes()
        hit = self._R.get(key)
        zz = np.asarray(z, dtype=np.float64).reshape(-1)
        if hit is None or zz.shape != hit[0].shape:
            i, zz = check_idx(idx, z, len(self._names))
            R = meas_noise(self._std, i, self._names) if i.size else np.zeros((0, 0))
            hit = self._R[key] = (i.astype(np.int64), R)
        return hit[0], zz, hit[1]


def kernel_inputs(
    model: Model, process_var: FloatArray, meas_std: FloatArray
) -> tuple[int, FloatArray, FilterInputs]:
    """What a compiled filter of `model` needs: the model's kernel code and parameters
    (`vehicles.encode`) and its FilterInputs. ValueError for a model without kernels."""
    enc = vehicles.encode(model)
    if enc is None:
        raise ValueError(f"no compiled kernels for the model {model.name}")
    code, prm = enc
    return code, prm, FilterInputs(process_var, meas_std, model.state_names)
