"""The Belief: what an estimator (or the truth, when none runs) tells a controller."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unimoto.models.base import FloatArray


@dataclass(frozen=True)
class Belief:
    """What an estimator believes about the plant.

    x: (n,) estimate in the paper model's state order.
    P: (n x n) its covariance (zeros when the state is known exactly).
    velocity: (2,) planar velocity estimate [m/s] (x_dot, y_dot) when the
      estimator carries one (the derivative-free filter does), else None.
    """

    x: FloatArray
    P: FloatArray
    velocity: FloatArray | None = None

    @staticmethod
    def exact(x: FloatArray, velocity: FloatArray | None = None) -> Belief:
        n = len(x)
        return Belief(np.array(x, dtype=np.float64), np.zeros((n, n)), velocity)
