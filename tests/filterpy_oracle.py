"""filterpy's ExtendedKalmanFilter driven as an EKF on a paper model: the test oracle of
estimators/ekf.py (the package itself does not run filterpy).

The prior mean comes from the nonlinear model through filterpy's documented hook
(`predict_x`): RK4 of `model.f` with the input held (models.base.rk4_step), angle states
wrapped; F = I + dt Jx from `model.jacobians`; innovations of angle states wrapped by
filterpy's `residual` hook; the posterior mean wrapped after each update.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from unimoto.models.base import FloatArray, Model, rk4_step, wrap_angle


class FilterpyEKF:
    """filterpy's EKF on `model` with meas_std (n,), process_var (n,), max_step [s]."""

    def __init__(
        self, model: Model, meas_std: FloatArray, process_var: FloatArray, max_step: float = 0.01
    ) -> None:
        from filterpy.kalman import ExtendedKalmanFilter

        class ModelMeanEKF(ExtendedKalmanFilter):  # type: ignore[misc]
            mean_step: Any

            def predict_x(self, u: FloatArray = 0) -> None:  # type: ignore[assignment]
                self.x = self.mean_step(self.x, u)

        self.model = model
        self.std = np.asarray(meas_std, dtype=np.float64)
        self.q = np.broadcast_to(np.asarray(process_var, dtype=np.float64), (model.n,))
        self.max_step = max_step
        self.mask = np.zeros(model.n, dtype=bool)
        self.mask[list(model.angle_states)] = True
        self.kf = ModelMeanEKF(dim_x=model.n, dim_z=model.n)

    def _wrap(self, x: FloatArray) -> FloatArray:
        out = np.array(x, dtype=np.float64)
        out[self.mask] = wrap_angle(out[self.mask])
        return out

    def reset(self, x0: FloatArray, P0: FloatArray) -> None:
        self.kf.x = self._wrap(x0)
        self.kf.P = np.array(P0, dtype=np.float64)

    def predict(self, u: FloatArray, dt: float) -> None:
        kf, model = self.kf, self.model
        kf.F = np.eye(model.n) + dt * model.jacobians(kf.x, u)[0]  # eq. 7.63
        kf.Q = np.diag(self.q * dt)
        steps = max(1, math.ceil(dt / self.max_step - 1e-9))

        def mean_step(x: FloatArray, u: FloatArray) -> FloatArray:
            for _ in range(steps):
                x = rk4_step(model.f, x, u, dt / steps)
            return self._wrap(x)

        kf.mean_step = mean_step
        kf.predict(u)

    def update(self, z: FloatArray, idx: np.ndarray) -> None:
        if len(idx) == 0:
            return
        C = np.eye(self.model.n)[idx]
        zmask = self.mask[idx]

        def residual(a: FloatArray, b: FloatArray) -> FloatArray:
            d = np.asarray(a, dtype=np.float64) - b
            d[zmask] = wrap_angle(d[zmask])
            return d

        self.kf.update(
            z,
            HJacobian=lambda _x: C,
            Hx=lambda x: x[idx],
            R=np.diag(self.std[idx] ** 2),
            residual=residual,
        )
        self.kf.x = self._wrap(self.kf.x)

    @property
    def x(self) -> FloatArray:
        return np.asarray(self.kf.x, dtype=np.float64)

    @property
    def P(self) -> FloatArray:
        return np.asarray(self.kf.P, dtype=np.float64)
