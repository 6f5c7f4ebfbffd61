"""An extended Kalman filter written from scratch as a unimoto estimator plugin.

It uses only what the plugin contract gives (docs/plugins.md): the paper's model
(ctx.model.f and ctx.model.jacobians), the control period, the sensors' channels and noise
(ctx.sensors) and its params. Any vehicle: the filter never names a state.

    predict:  x <- x + dt f(x, u)                      (Euler; the input held over dt)
              P <- A P A' + W,  A = I + dt df/dx,  W = diag(q) dt
    update:   y = z - x[idx]  (angles wrapped to [-pi, pi))
              S = P[idx, idx] + R[idx, idx],  K = P[:, idx] S^-1
              x <- x + K y,  P <- (I - K C) P (I - K C)' + K R K'   (Joseph form)

q (params.process_var, per state and second, default 0.01) is the process noise; R comes
from the sensors' noise. Use it from a scenario (examples/ on PYTHONPATH):

    estimator: {kind: plugin, factory: "gps_ekf:make_estimator",
                measure: [x, y], noise_std: [0.05, 0.05], params: {process_var: 0.001}}
"""

from __future__ import annotations

import numpy as np

from unimoto.harness.plugins import Belief, EstimatorContext, FloatArray, Model

DEFAULTS = {"process_var": 0.01}


class GpsEkf:
    """The filter object: reset(x0, P0), predict(u, dt), update(z, idx), and `belief`."""

    def __init__(self, model: Model, meas_std: FloatArray, process_var: float) -> None:
        self.model = model
        self.R = np.diag(np.nan_to_num(np.asarray(meas_std, dtype=np.float64)) ** 2)
        self.q = np.full(model.n, process_var)
        self.angles = list(model.angle_states)
        self.x = np.zeros(model.n)
        self.P = np.eye(model.n)

    @property
    def belief(self) -> Belief:
        return Belief(self.x.copy(), self.P.copy())

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        self.x = np.array(x0, dtype=np.float64)
        self.P = np.array(P0, dtype=np.float64)
        return self.belief

    def predict(self, u: FloatArray, dt: float) -> Belief:
        A_c, _ = self.model.jacobians(self.x, u)
        A = np.eye(self.model.n) + dt * A_c
        self.x = self.x + dt * self.model.f(self.x, u)
        self.P = A @ self.P @ A.T + np.diag(self.q * dt)
        return self.belief

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        idx = np.asarray(idx, dtype=np.intp)
        if len(idx) == 0:  # no channel due at this step
            return self.belief
        n = self.model.n
        C = np.eye(n)[idx]
        y = np.asarray(z, dtype=np.float64) - self.x[idx]
        for k, i in enumerate(idx):
            if i in self.angles:
                y[k] = (y[k] + np.pi) % (2.0 * np.pi) - np.pi
        R = self.R[np.ix_(idx, idx)]
        S = C @ self.P @ C.T + R
        K = np.linalg.solve(S, C @ self.P).T  # P C' S^-1 (S and P symmetric)
        self.x = self.x + K @ y
        I_KC = np.eye(n) - K @ C
        self.P = I_KC @ self.P @ I_KC.T + K @ R @ K.T
        self.P = 0.5 * (self.P + self.P.T)  # symmetric to the last bit
        return self.belief


def make_estimator(ctx: EstimatorContext) -> GpsEkf:
    """The factory: process_var from estimator.params (positive), default above."""
    unknown = set(ctx.params) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"unknown params {sorted(unknown)} (known: {sorted(DEFAULTS)})")
    q = float(ctx.params.get("process_var", DEFAULTS["process_var"]))
    if not q > 0.0:
        raise ValueError("process_var must be positive")
    return GpsEkf(ctx.model, ctx.sensors.state_noise_std, q)
