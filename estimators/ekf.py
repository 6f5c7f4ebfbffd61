"""Extended Kalman filter on a paper model (eqs. 7.59-7.64), built on filterpy.

The mean is propagated through the nonlinear model (RK4, input held over dt); the
covariance through the first-order transition A = I + dt Jx (eq. 7.63, generalized
to any `Model`). Measurements select states by index: C = rows of I (eq. 7.64).
Innovations of angle states (theta, psi, phi, delta) are wrapped to [-pi, pi).

The helpers at the top (noise matrices, index checks, propagation) are shared by the
other filters of this package.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from functools import partial

import numpy as np

from unimoto.models.base import FloatArray, Model, rk4_step, wrap_angle
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError

DEFAULT_PROCESS_VAR = 0.1  # per second: 1e-3 per step at 100 Hz, the seed's sigma^2 (eq. 7.63 text)


# --------------------------------------------------------------------------- shared helpers


def process_noise(
    process_var: float | Sequence[float] | FloatArray, n: int, dt: float
) -> FloatArray:
    """Q (n x n) over one step: diag(process_var) * dt.

    process_var is the intensity of white process noise per state, per second
    ([state unit]^2 / s), so the filter behaves the same at any loop rate. The seed's
    sigma^2 = 1e-3 per step at 100 Hz is process_var = 0.1.
    """
    q = np.broadcast_to(np.asarray(process_var, dtype=np.float64), (n,))
    return np.diag(q * dt)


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
    """Validate measured indices idx (k,) and measurements z (k,); return them as arrays."""
    i = np.asarray(idx)
    zz = np.asarray(z, dtype=np.float64).reshape(-1)
    if i.size == 0:
        return np.zeros(0, dtype=np.intp), zz[:0]
    if i.ndim != 1 or not np.all(np.equal(np.mod(i, 1), 0)):
        raise EstimatorError(f"idx must be a 1-D array of state indices, got {idx!r}")
    i = i.astype(np.intp)
    if np.any(i < 0) or np.any(i >= n) or len(set(i.tolist())) != i.size:
        raise EstimatorError(f"idx must hold distinct state indices in [0, {n}), got {i.tolist()}")
    if zz.shape != i.shape:
        raise EstimatorError(f"z has shape {zz.shape} but idx names {i.size} states")
    return i, zz


def meas_noise(meas_std: FloatArray, idx: np.ndarray, state_names: Sequence[str]) -> FloatArray:
    """R (k x k) = diag(meas_std[idx]^2); raise EstimatorError for a non-positive std."""
    s = meas_std[idx]
    bad = [state_names[i] for i, si in zip(idx, s, strict=True) if not (np.isfinite(si) and si > 0)]
    if bad:
        raise EstimatorError(f"meas_std must be finite and > 0 for measured states: {bad}")
    return np.diag(s**2)


def selection_matrix(idx: np.ndarray, n: int) -> FloatArray:
    """C (k x n): the rows of I named by idx (eq. 7.64)."""
    return np.asarray(np.eye(n)[idx], dtype=np.float64)


def angle_mask(model: Model) -> np.ndarray:
    """(n,) bool, True for the model's angle states."""
    mask = np.zeros(model.n, dtype=bool)
    mask[list(model.angle_states)] = True
    return mask


def wrap_states(x: FloatArray, mask: np.ndarray) -> FloatArray:
    """x (n,) with the entries flagged in mask wrapped to [-pi, pi)."""
    out = np.array(x, dtype=np.float64)
    out[mask] = wrap_angle(out[mask])
    return out


def residual(a: FloatArray, b: FloatArray, mask: np.ndarray) -> FloatArray:
    """a - b (k,), angle entries (mask (k,)) wrapped to [-pi, pi)."""
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    d[mask] = wrap_angle(d[mask])
    return d


def propagate(
    model: Model, x: FloatArray, u: FloatArray, dt: float, *, max_step: float = 0.01
) -> FloatArray:
    """x(t + dt) of x_dot = f(x, u), u held, by RK4 in ceil(dt / max_step) equal steps."""
    steps = max(1, int(np.ceil(dt / max_step - 1e-9)))
    h = dt / steps
    x = np.asarray(x, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    for _ in range(steps):
        x = rk4_step(model.f, x, u, h)
    return x


def transition(model: Model, x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """A (n x n) = I + dt Jx(x, u): the first-order discrete transition (eq. 7.63)."""
    jx, _ = model.jacobians(np.asarray(x, dtype=np.float64), np.asarray(u, dtype=np.float64))
    return np.eye(model.n) + dt * np.asarray(jx)


def check_belief_init(x0: FloatArray, P0: FloatArray, n: int) -> tuple[FloatArray, FloatArray]:
    """x0 (n,), P0 (n x n) as float arrays; raise EstimatorError on wrong shapes / non-finite."""
    x = np.array(x0, dtype=np.float64).reshape(-1)
    P = np.array(P0, dtype=np.float64)
    if x.shape != (n,) or P.shape != (n, n):
        raise EstimatorError(f"reset needs x0 ({n},) and P0 ({n}x{n}), got {x.shape}, {P.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(P))):
        raise EstimatorError("reset: x0 and P0 must be finite")
    return x, P


# --------------------------------------------------------------------------- functional EKF


def ekf_predict(
    model: Model,
    x: FloatArray,
    P: FloatArray,
    u: FloatArray,
    dt: float,
    Q: FloatArray,
    *,
    max_step: float = 0.01,
) -> tuple[FloatArray, FloatArray]:
    """Time update (eq. 7.61): x^- = RK4 of the model over dt, P^- = A P A' + Q.

    x (n,), P (n x n), u (m,), Q (n x n) -> (x^- (n,), P^- (n x n)); A = I + dt Jx at (x, u).
    """
    from filterpy.kalman import predict as kf_predict  # filterpy loads scipy.stats: on use

    A = transition(model, x, u, dt)  # eq. 7.63
    _, P_minus = kf_predict(x, P, A, Q)  # P^- = A P A' + Q
    x_minus = wrap_states(propagate(model, x, u, dt, max_step=max_step), angle_mask(model))
    return x_minus, P_minus


def ekf_update(
    x: FloatArray,
    P: FloatArray,
    z: FloatArray,
    idx: np.ndarray,
    R: FloatArray,
    mask: np.ndarray,
) -> tuple[FloatArray, FloatArray]:
    """Measurement update with C = I[idx] (eq. 7.64) and wrapped angle innovations.

    x (n,), P (n x n), z (k,), idx (k,), R (k x k), mask (n,) angle flags
    -> (x (n,), P (n x n)). filterpy's functional update forms y = z - C x; it is given
    z' = C x + wrap(z - C x) so that y is the wrapped innovation.
    """
    if idx.size == 0:
        return x, P
    from filterpy.kalman import update as kf_update

    C = selection_matrix(idx, len(x))
    y = residual(z, x[idx], mask[idx])
    x_new, P_new = kf_update(x, P, x[idx] + y, R, C)  # K = P C' S^-1; Joseph form for P
    return wrap_states(x_new, mask), P_new


# --------------------------------------------------------------------------- the object


@functools.cache
def _model_mean_ekf() -> type:
    """filterpy's EKF with the prior mean taken from the nonlinear model (its documented
    hook); made at first use, as filterpy's import loads scipy.stats (about 18 MB)."""
    from filterpy.kalman import ExtendedKalmanFilter

    class ModelMeanEKF(ExtendedKalmanFilter):  # type: ignore[misc]
        x: FloatArray
        mean_step: Callable[[FloatArray, FloatArray], FloatArray]

        def predict_x(self, u: FloatArray = 0) -> None:  # type: ignore[assignment]
            self.x = self.mean_step(self.x, u)

    return ModelMeanEKF


class EKF:
    """Extended Kalman filter on `model` (Estimator protocol).

    Keyword-only:
      model: the paper model (any n; unicycle n = 3, motorcycle n = 7).
      meas_std: (n,) measurement noise std per state, in the state's unit; only the
        entries of measured states are used, R = diag(meas_std[idx]^2).
      process_var: float or (n,): Q diagonal per second ([unit]^2/s); Q = diag * dt.
      max_step: largest RK4 step of the mean propagation [s].
    """

    def __init__(
        self,
        *,
        model: Model,
        meas_std: Sequence[float] | FloatArray,
        process_var: float | Sequence[float] | FloatArray = DEFAULT_PROCESS_VAR,
        max_step: float = 0.01,
    ) -> None:
        self.model = model
        self.meas_std = check_meas_std(meas_std, model.n)
        self.process_var = check_process_var(process_var, model.n)
        self.max_step = float(max_step)
        self._mask = angle_mask(model)
        self._kf = _model_mean_ekf()(dim_x=model.n, dim_z=model.n)
        self._kf.x = np.zeros(model.n)
        self._kf.P = np.eye(model.n)

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        x, P = check_belief_init(x0, P0, self.model.n)
        self._kf.x = wrap_states(x, self._mask)
        self._kf.P = P
        return self.belief

    def predict(self, u: FloatArray, dt: float) -> Belief:
        u = np.asarray(u, dtype=np.float64)
        kf = self._kf
        kf.F = transition(self.model, kf.x, u, dt)  # A = I + dt Jx (eq. 7.63)
        kf.Q = process_noise(self.process_var, self.model.n, dt)
        kf.mean_step = partial(self._mean_step, dt=dt)
        kf.predict(u)  # x^- = model over dt; P^- = A P A' + Q
        return self.belief

    def _mean_step(self, x: FloatArray, u: FloatArray, *, dt: float) -> FloatArray:
        return wrap_states(propagate(self.model, x, u, dt, max_step=self.max_step), self._mask)

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        i, zz = check_idx(idx, z, self.model.n)
        if i.size == 0:
            return self.belief
        R = meas_noise(self.meas_std, i, self.model.state_names)
        C = selection_matrix(i, self.model.n)
        zmask = self._mask[i]
        self._kf.update(
            zz,
            HJacobian=lambda _x: C,  # eq. 7.64
            Hx=lambda x: x[i],
            R=R,
            residual=lambda a, b: residual(a, b, zmask),
        )
        self._kf.x = wrap_states(self._kf.x, self._mask)
        return self.belief

    @property
    def belief(self) -> Belief:
        return Belief(np.array(self._kf.x, dtype=np.float64), np.array(self._kf.P))
