"""A reference tabulated once on the loop's time grid.

The loop and the controller ask for the reference at every control step t_k and,
for the feedforward over the hold interval, at t_k + Ts/2. Evaluating a spline
reference there costs 0.1-0.3 ms a call; sampling it once, in one vectorized
call over the grid of half control periods, makes each later look-up an index.
Times off the grid fall back to the wrapped reference.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from unimoto.models.base import FloatArray, Reference


class BatchedReference(Reference, Protocol):
    """A Reference that can also be evaluated at many times at once."""

    def states(self, t: FloatArray) -> FloatArray: ...  # (N,) -> (N, n)

    def inputs(self, t: FloatArray) -> FloatArray: ...  # (N,) -> (N, m)

    def flats(self, t: FloatArray) -> FloatArray: ...  # (N,) -> (3, N, 2)


class TabulatedReference:
    """`ref` sampled at t = j * dt / 2, j = 0 .. 2 * n_steps + 2."""

    def __init__(self, ref: BatchedReference, *, dt: float, n_steps: int) -> None:
        self._ref = ref
        self._h = dt / 2.0
        t = np.arange(2 * n_steps + 3, dtype=np.float64) * self._h
        self._x = np.asarray(ref.states(t), dtype=np.float64)
        self._u = np.asarray(ref.inputs(t), dtype=np.float64)
        self._f = np.asarray(ref.flats(t), dtype=np.float64)

    @property
    def state_names(self) -> tuple[str, ...]:
        return self._ref.state_names

    def _index(self, t: float) -> int | None:
        j = int(round(t / self._h))
        if 0 <= j < len(self._x) and abs(j * self._h - t) <= 1e-9 * max(1.0, abs(t)):
            return j
        return None

    def rows(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(states (N x n), inputs (N x m)) at the times t (N,): `state` and `input` of
        each time, the table's rows looked up at once where t is on the grid."""
        t = np.asarray(t, dtype=np.float64)
        j = np.round(t / self._h).astype(np.int64)  # round half to even, as round()
        on = (j >= 0) & (j < len(self._x))
        on &= np.abs(j * self._h - t) <= 1e-9 * np.maximum(1.0, np.abs(t))
        jj = np.where(on, j, 0)
        xs, us = self._x[jj], self._u[jj]
        for i in np.flatnonzero(~on):  # off the grid: the wrapped reference
            xs[i], us[i] = self._ref.state(float(t[i])), self._ref.input(float(t[i]))
        return xs, us

    def state(self, t: float) -> FloatArray:
        j = self._index(t)
        return self._ref.state(t) if j is None else self._x[j].copy()

    def input(self, t: float) -> FloatArray:
        j = self._index(t)
        return self._ref.input(t) if j is None else self._u[j].copy()

    def flat(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        j = self._index(t)
        if j is None:
            return self._ref.flat(t)
        return self._f[0, j].copy(), self._f[1, j].copy(), self._f[2, j].copy()
