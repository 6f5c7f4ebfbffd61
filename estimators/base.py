"""The estimator contract: predict/update over a Belief."""

from __future__ import annotations

from typing import Protocol

from unimoto.models.base import FloatArray
from unimoto.models.belief import Belief


class Estimator(Protocol):
    """A recursive state estimator.

    `predict(u, dt)` propagates the belief over dt seconds with input u (m,)
    held (zero-order hold). `update(z, idx)` fuses measurements z (k,) of the
    states with indices idx (k,) (a sensor may be slower than the loop, so idx
    changes from step to step). Both return the new belief.
    """

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief: ...

    def predict(self, u: FloatArray, dt: float) -> Belief: ...

    def update(self, z: FloatArray, idx: FloatArray) -> Belief: ...

    @property
    def belief(self) -> Belief: ...
