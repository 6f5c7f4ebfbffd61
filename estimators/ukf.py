"""Unscented Kalman filter baseline on a paper model, built on filterpy.

Sigma points: Van der Merwe's scaled set (filterpy's MerweScaledSigmaPoints). Angle
states are handled by explicit callables: residuals wrapped to [-pi, pi), means of
angles taken through sin/cos (atan2 of the weighted sums), the state sum wrapped.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from unimoto.estimators.checks import (
    DEFAULT_PROCESS_VAR,
    angle_mask,
    check_belief_init,
    check_idx,
    check_meas_std,
    check_measured_std,
    check_process_var,
    kernel_model,
)
from unimoto.estimators.propagation import (
    meas_noise,
    process_noise,
    propagate,
    residual,
    wrap_states,
)
from unimoto.models.base import FloatArray, Model
from unimoto.models.belief import Belief


def angle_aware_mean(sigmas: FloatArray, Wm: FloatArray, mask: np.ndarray) -> FloatArray:
    """Weighted mean of sigma points (2n+1 x k) with weights Wm (2n+1,).

    Columns flagged in mask (k,) are angles: their mean is atan2(sum Wm sin, sum Wm cos).
    """
    s = np.atleast_2d(sigmas)
    mean = Wm @ s
    if np.any(mask):
        a = s[:, mask]
        mean[mask] = np.arctan2(Wm @ np.sin(a), Wm @ np.cos(a))
    return np.asarray(mean, dtype=np.float64)


class UKF:
    """Unscented Kalman filter on `model` (Estimator protocol).

    Keyword-only:
      model, meas_std (n,), process_var (float or (n,), Q diagonal per second),
      max_step: as for `estimators.ekf.EKF`.
      alpha, beta, kappa: sigma-point spread (defaults 1, 2, 0: lambda = 0, all mean
        weights >= 0, so angle means and covariances stay well defined at n = 7).
    """

    def __init__(
        self,
        *,
        model: Model,
        meas_std: Sequence[float] | FloatArray,
        process_var: float | Sequence[float] | FloatArray = DEFAULT_PROCESS_VAR,
        alpha: float = 1.0,
        beta: float = 2.0,
        kappa: float = 0.0,
        max_step: float = 0.01,
    ) -> None:
        n = model.n
        self._code, self._prm = kernel_model(model, "the UKF")
        self.model = model
        self.meas_std = check_meas_std(meas_std, n)
        self.process_var = check_process_var(process_var, n)
        self.max_step = float(max_step)
        self._mask = angle_mask(model)
        mask = self._mask
        from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

        points = MerweScaledSigmaPoints(
            n,
            alpha=alpha,
            beta=beta,
            kappa=kappa,
            subtract=lambda a, b: residual(a, b, mask),
        )
        self._ukf = UnscentedKalmanFilter(
            dim_x=n,
            dim_z=n,
            dt=0.01,
            hx=lambda x: x,
            fx=self._fx,
            points=points,
            x_mean_fn=lambda s, w: wrap_states(angle_aware_mean(s, w, mask), mask),
            residual_x=lambda a, b: residual(a, b, mask),
        )
        self._ukf.state_add = lambda x, dx: wrap_states(np.asarray(x) + dx, mask)

    def _fx(self, x: FloatArray, dt: float, u: FloatArray) -> FloatArray:
        return propagate(self._code, self._prm, x, u, dt, self.max_step)

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        x, P = check_belief_init(x0, P0, self.model.n)
        self._ukf.x = wrap_states(x, self._mask)
        self._ukf.P = P
        return self.belief

    def predict(self, u: FloatArray, dt: float) -> Belief:
        self._ukf.Q = process_noise(self.process_var, dt)
        self._ukf.predict(dt=dt, u=np.asarray(u, dtype=np.float64))
        return self.belief

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        i, zz = check_idx(idx, z, self.model.n)
        if i.size == 0:
            return self.belief
        check_measured_std(self.meas_std, i, self.model.state_names)
        R = meas_noise(self.meas_std, i)
        zmask = self._mask[i]
        ukf = self._ukf
        ukf.residual_z = lambda a, b: residual(a, b, zmask)
        ukf.z_mean = lambda s, w: angle_aware_mean(s, w, zmask)
        # Sigma points drawn from the current belief: filterpy redraws them at the end of
        # predict only, so after reset or a first update in the same step they would be stale.
        ukf.sigmas_f = ukf.points_fn.sigma_points(ukf.x, ukf.P)
        ukf.update(zz, R=R, hx=lambda x: np.asarray(x)[i])
        return self.belief

    @property
    def belief(self) -> Belief:
        return Belief(np.array(self._ukf.x, dtype=np.float64), np.array(self._ukf.P))
