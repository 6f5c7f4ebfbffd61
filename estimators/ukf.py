"""Unscented Kalman filter baseline on a paper model.

Sigma points: Van der Merwe's scaled set (2n + 1 points, weights Wm, Wc from alpha, beta,
kappa), drawn by the upper Cholesky factor U of (lambda + n) P (LAPACK dpotrf, the routine
scipy.linalg.cholesky calls): chi_0 = x, chi_k = x + U[k], chi_{n+k} = x - U[k]. Angle
states are handled explicitly: residuals wrapped to [-pi, pi), means of angles taken
through sin/cos (atan2 of the weighted sums), the state sum wrapped.

One source (models/kernel.py): the filter's steps are kernels over a `UkfRecord`
(parameters and state, updated in place), in the arithmetic order of filterpy's
UnscentedKalmanFilter with MerweScaledSigmaPoints and its unscented transform (the
loop form with a residual function), so the numbers are filterpy's (tests/test_estimators.py
checks them against it). `UKF` builds the record and runs the kernels through entries on
its backend; a kernel's failure is a status code that `_ERRORS` turns into the exception
filterpy raised (scipy's cholesky, numpy's inv).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from unimoto.estimators.checks import (
    angle_mask,
    check_belief_init,
    check_idx,
    check_meas_std,
    check_process_var,
    kernel_model,
)
from unimoto.estimators.ekf import DEFAULT_PROCESS_VAR
from unimoto.estimators.propagation import propagate, wrap_states
from unimoto.models import lapack, linalg, vehicles
from unimoto.models.base import FloatArray, Model
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError
from unimoto.models.kernel import DEFAULT_BACKEND, Backend, entry, kernel
from unimoto.models.primitives import arctan2, power

# Status codes of the kernels (turned into exceptions by `_ERRORS`).
OK = 0
BAD_STD = 1  # a measured channel's meas_std is not finite and > 0
NOT_FINITE = 2  # (lambda + n) P holds an inf or a nan (scipy's cholesky: ValueError)
NOT_POSITIVE = 3  # dpotrf found a leading minor not positive definite (record.info)
SINGULAR = 4  # the innovation covariance S is singular (numpy's inv: LinAlgError)


class UkfRecord(NamedTuple):
    """Parameters and state of the UKF; arrays updated in place. n states, 2n + 1 points.

    code, prm: the model's kernel code and parameters (`vehicles.encode`; code -1 for a
      model without kernels, whose sigma points the caller propagates).
    mask: (n,) bool, the angle states.
    meas_std: (n,) measurement std per state.
    process_var: (n,) Q diagonal per second; Q = diag(process_var) dt.
    max_step: largest RK4 step of the propagation [s].
    alpha, kappa: sigma-point spread (lambda = alpha^2 (n + kappa) - n).
    Wm, Wc: (2n + 1,) mean and covariance weights.
    x: (n,) mean; P: (n x n) covariance.
    sigmas: (2n + 1 x n) sigma points of (x, P), valid while fresh[0].
    fresh: (1,) bool, sigmas were drawn from the current (x, P).
    info: (1,) int64, dpotrf's info of the last failed draw.
    """

    code: int
    prm: FloatArray
    mask: np.ndarray
    meas_std: FloatArray
    process_var: FloatArray
    max_step: float
    alpha: float
    kappa: float
    Wm: FloatArray
    Wc: FloatArray
    x: FloatArray
    P: FloatArray
    sigmas: FloatArray
    fresh: np.ndarray
    info: np.ndarray


@kernel
def merwe_weights(n: int, alpha: float, beta: float, kappa: float) -> tuple[FloatArray, FloatArray]:
    """(Wm, Wc) (2n + 1,) of Van der Merwe's scaled sigma points (filterpy's arithmetic)."""
    a2 = power(alpha, 2.0)
    lam = a2 * (n + kappa) - n
    c = 0.5 / (n + lam)
    Wc = np.full(2 * n + 1, c)
    Wm = np.full(2 * n + 1, c)
    Wc[0] = lam / (n + lam) + (1 - a2 + beta)
    Wm[0] = lam / (n + lam)
    return Wm, Wc


def record(
    model: Model,
    meas_std: FloatArray,
    process_var: FloatArray,
    max_step: float,
    alpha: float,
    beta: float,
    kappa: float,
) -> UkfRecord:
    """A UkfRecord for `model` with these parameters, x = 0 and P = I."""
    n = model.n
    enc = vehicles.encode(model)
    code, prm = enc if enc is not None else (-1, np.zeros(0))
    Wm, Wc = merwe_weights(n, float(alpha), float(beta), float(kappa))
    return UkfRecord(
        code=int(code),
        prm=np.ascontiguousarray(prm, dtype=np.float64),
        mask=angle_mask(model),
        meas_std=np.ascontiguousarray(meas_std, dtype=np.float64),
        process_var=np.ascontiguousarray(process_var, dtype=np.float64),
        max_step=float(max_step),
        alpha=float(alpha),
        kappa=float(kappa),
        Wm=Wm,
        Wc=Wc,
        x=np.zeros(n),
        P=np.eye(n),
        sigmas=np.zeros((2 * n + 1, n)),
        fresh=np.zeros(1, dtype=np.bool_),
        info=np.zeros(1, dtype=np.int64),
    )


# --------------------------------------------------------------------------- the pieces


@kernel
def residual(a: FloatArray, b: FloatArray, mask: np.ndarray) -> FloatArray:
    """a - b (k,), angle entries (mask (k,)) wrapped to [-pi, pi) (`ekf.residual`)."""
    d = a - b
    for i in range(len(d)):
        if mask[i]:
            d[i] = vehicles.wrap(d[i])
    return d


@kernel
def cholesky_upper(M: FloatArray) -> tuple[int, FloatArray]:
    """(info, U): U upper triangular with U' U = M (n x n), by LAPACK dpotrf on M's upper
    triangle, as scipy.linalg.cholesky (lower part zero); info > 0 when not positive
    definite (U then partial)."""
    n = M.shape[0]
    a = linalg.fortran(M)
    info = linalg.int32(0)
    nn = linalg.int32(n)
    uplo = linalg.char(linalg.CHAR_U)
    lapack.dpotrf(uplo.ctypes.data, nn.ctypes.data, a.ctypes.data, nn.ctypes.data,
                  info.ctypes.data)  # fmt: skip
    linalg.alive((nn, info), a, uplo)
    U = np.zeros((n, n))
    for j in range(n):
        for i in range(j + 1):
            U[i, j] = a[j, i]  # column-major (i, j), i <= j: the upper triangle
    return info[0], U


@kernel
def sigma_points(rec: UkfRecord, x: FloatArray, P: FloatArray) -> tuple[int, FloatArray]:
    """(status, sigmas (2n + 1 x n)): x, x + U[k], x - U[k] with U' U = (lambda + n) P,
    angle entries wrapped (filterpy: subtract(x, -U[k]), subtract(x, U[k])). NOT_FINITE or
    NOT_POSITIVE (rec.info = dpotrf's info) when the factor does not exist."""
    n = len(x)
    lam = power(rec.alpha, 2.0) * (n + rec.kappa) - n
    M = (lam + n) * P
    sigmas = np.zeros((2 * n + 1, n))
    if not np.all(np.isfinite(M)):
        return NOT_FINITE, sigmas
    info, U = cholesky_upper(M)
    if info != 0:
        rec.info[0] = info
        return NOT_POSITIVE, sigmas
    sigmas[0] = x
    for k in range(n):
        sigmas[k + 1] = residual(x, -U[k], rec.mask)
        sigmas[n + k + 1] = residual(x, U[k], rec.mask)
    return OK, sigmas


@kernel
def weighted_sum(w: FloatArray, A: FloatArray) -> FloatArray:
    """w @ A (k,) for w (N,), A (N x k), by the BLAS routine numpy's matmul takes for it:
    ddot when A has one column, gemv otherwise (numba's @ would take gemv for both)."""
    if A.shape[1] == 1:
        out = np.empty(1)
        out[0] = np.dot(w, np.ascontiguousarray(A[:, 0]))
        return out
    return w @ A


@kernel
def angle_aware_mean(sigmas: FloatArray, Wm: FloatArray, mask: np.ndarray) -> FloatArray:
    """Weighted mean (k,) of sigma points (2n + 1 x k) with weights Wm (2n + 1,).

    Columns flagged in mask (k,) are angles: their mean is atan2(sum Wm sin, sum Wm cos).
    """
    mean = weighted_sum(Wm, sigmas)
    na = 0
    for j in range(len(mask)):
        if mask[j]:
            na += 1
    if na == 0:
        return mean
    # sin and cos of sigmas[:, mask], which numpy lays out column-major: the sums run
    # over that layout (BLAS gemv "T", not "N"), so that they are the same numbers.
    sin_t = np.empty((na, sigmas.shape[0]))
    cos_t = np.empty((na, sigmas.shape[0]))
    c = 0
    for j in range(len(mask)):
        if mask[j]:
            sin_t[c] = np.sin(sigmas[:, j])
            cos_t[c] = np.cos(sigmas[:, j])
            c += 1
    s = weighted_sum(Wm, sin_t.T)
    co = weighted_sum(Wm, cos_t.T)
    c = 0
    for j in range(len(mask)):
        if mask[j]:
            mean[j] = arctan2(s[c], co[c])
            c += 1
    return mean


@kernel
def unscented_covariance(
    sigmas: FloatArray, mean: FloatArray, Wc: FloatArray, noise: FloatArray, mask: np.ndarray
) -> FloatArray:
    """sum_k Wc[k] r_k r_k' + noise, r_k = residual(sigmas[k], mean) (filterpy's
    unscented_transform with a residual function)."""
    k = len(mean)
    P = np.zeros((k, k))
    for i in range(sigmas.shape[0]):
        y = residual(sigmas[i], mean, mask)
        P += Wc[i] * np.outer(y, y)
    P += noise
    return P


# --------------------------------------------------------------------------- the filter steps


@kernel
def reset(rec: UkfRecord, x0: FloatArray, P0: FloatArray) -> None:
    """Belief (x0 (n,), angles wrapped; P0 (n x n))."""
    rec.x[:] = wrap_states(x0, rec.mask)
    rec.P[:, :] = P0
    rec.fresh[0] = False


@kernel
def draw(rec: UkfRecord) -> int:
    """Sigma points of the current (x, P) into rec.sigmas (kept while fresh); a status."""
    if rec.fresh[0]:
        return OK
    status, sigmas = sigma_points(rec, rec.x, rec.P)
    if status != OK:
        return status
    rec.sigmas[:, :] = sigmas
    rec.fresh[0] = True
    return OK


@kernel
def propagate_sigmas(rec: UkfRecord, u: FloatArray, dt: float) -> FloatArray:
    """Each of rec.sigmas through the model over dt (RK4, u held; `propagate`)."""
    out = np.empty_like(rec.sigmas)
    for i in range(rec.sigmas.shape[0]):
        out[i] = propagate(rec.code, rec.prm, rec.sigmas[i], u, dt, rec.max_step)
    return out


@kernel
def predict_from(rec: UkfRecord, sigmas_f: FloatArray, dt: float) -> int:
    """The time update from the propagated sigma points sigmas_f (2n + 1 x n): x^- their
    angle-aware mean (wrapped), P^- their covariance + Q (Q = diag(process_var) dt); then
    the sigma points of (x^-, P^-), drawn as filterpy does at the end of predict."""
    n = len(rec.x)
    Q = np.zeros((n, n))
    for i in range(n):
        Q[i, i] = rec.process_var[i] * dt
    x = wrap_states(angle_aware_mean(sigmas_f, rec.Wm, rec.mask), rec.mask)
    P = unscented_covariance(sigmas_f, x, rec.Wc, Q, rec.mask)
    rec.x[:] = x
    rec.P[:, :] = P
    rec.fresh[0] = False
    return draw(rec)


@kernel
def predict(rec: UkfRecord, u: FloatArray, dt: float) -> int:
    """Time update over dt [s] with input u (m,) held, on a model with kernels; a status."""
    status = draw(rec)
    if status != OK:
        return status
    return predict_from(rec, propagate_sigmas(rec, u, dt), dt)


@kernel
def update(rec: UkfRecord, z: FloatArray, idx: np.ndarray) -> int:
    """Fuse z (k,) of the states idx (k,) (distinct, k may be 0), R = diag(meas_std[idx]^2),
    h(x) = x[idx]; filterpy's update (K = Pxz S^-1, P = P - K S K'); a status."""
    k = len(idx)
    if k == 0:
        return OK
    R = np.zeros((k, k))
    zmask = np.empty(k, dtype=np.bool_)
    for r in range(k):
        s = rec.meas_std[idx[r]]
        if not (np.isfinite(s) and s > 0.0):
            return BAD_STD
        R[r, r] = s * s
        zmask[r] = rec.mask[idx[r]]
    status = draw(rec)
    if status != OK:
        return status
    sigmas_f = rec.sigmas
    N = sigmas_f.shape[0]
    sigmas_h = np.empty((N, k))
    for i in range(N):
        for r in range(k):
            sigmas_h[i, r] = sigmas_f[i, idx[r]]
    zp = angle_aware_mean(sigmas_h, rec.Wm, zmask)
    S = unscented_covariance(sigmas_h, zp, rec.Wc, R, zmask)
    info, SI = linalg.gesv(S, np.eye(k))  # numpy's inv: dgesv with B = I
    if info != 0:
        return SINGULAR
    n = len(rec.x)
    Pxz = np.zeros((n, k))
    for i in range(N):
        dx = residual(sigmas_f[i], rec.x, rec.mask)
        dz = residual(sigmas_h[i], zp, zmask)
        Pxz += rec.Wc[i] * np.outer(dx, dz)
    K = np.dot(Pxz, SI)  # Kalman gain
    y = residual(z, zp, zmask)
    x = wrap_states(rec.x + np.dot(K, y), rec.mask)
    P = rec.P - np.dot(K, np.dot(S, K.T))
    rec.x[:] = x
    rec.P[:, :] = P
    rec.fresh[0] = False
    return OK


# --------------------------------------------------------------------------- the entries

RESET = entry(reset)
PREDICT = entry(predict)
UPDATE = entry(update)


# --------------------------------------------------------------------------- the object


def _bad_std(f: UKF, idx: np.ndarray) -> Exception:
    s = f.meas_std[idx]
    names = f.model.state_names
    bad = [names[i] for i, si in zip(idx, s, strict=True) if not (np.isfinite(si) and si > 0)]
    return EstimatorError(f"meas_std must be finite and > 0 for measured states: {bad}")


def _not_finite(f: UKF, idx: np.ndarray) -> Exception:
    return ValueError("array must not contain infs or NaNs")


def _not_positive(f: UKF, idx: np.ndarray) -> Exception:
    info = int(f.record.info[0])
    return np.linalg.LinAlgError(f"{info}-th leading minor of the array is not positive definite")


def _singular(f: UKF, idx: np.ndarray) -> Exception:
    return np.linalg.LinAlgError("Singular matrix")


# The one table: a kernel's status code -> the exception the filter raises.
_ERRORS: dict[int, Callable[[UKF, np.ndarray], Exception]] = {
    BAD_STD: _bad_std,
    NOT_FINITE: _not_finite,
    NOT_POSITIVE: _not_positive,
    SINGULAR: _singular,
}


class UKF:
    """Unscented Kalman filter on `model` (Estimator protocol).

    Keyword-only:
      model, meas_std (n,), process_var (float or (n,), Q diagonal per second),
      max_step: as for `estimators.ekf.EKF`.
      alpha, beta, kappa: sigma-point spread (defaults 1, 2, 0: lambda = 0, all mean
        weights >= 0, so angle means and covariances stay well defined at n = 7).
      backend: "compiled" (the kernels' numba entries) or "interpreted" (run as written).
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
        backend: Backend = DEFAULT_BACKEND,
    ) -> None:
        if backend not in ("compiled", "interpreted"):
            raise EstimatorError(f"backend must be 'compiled' or 'interpreted', got {backend!r}")
        n = model.n
        self._code, self._prm = kernel_model(model, "the UKF")
        self.model = model
        self.meas_std = check_meas_std(meas_std, n)
        self.process_var = check_process_var(process_var, n)
        self.max_step = float(max_step)
        self.backend: Backend = backend
        self.record = record(
            model, self.meas_std, self.process_var, self.max_step, alpha, beta, kappa
        )

    def error(self, status: int, idx: np.ndarray) -> Exception:
        """The exception of a kernel's refusal `status` at an update of the states idx."""
        return _ERRORS[status](self, np.asarray(idx, dtype=np.int64))

    def _check(self, status: int, idx: np.ndarray) -> None:
        if status != OK:
            raise self.error(status, idx)

    def reset(self, x0: FloatArray, P0: FloatArray) -> Belief:
        x, P = check_belief_init(x0, P0, self.model.n)
        RESET.run(self.backend)(self.record, x, np.ascontiguousarray(P))
        return self.belief

    def predict(self, u: FloatArray, dt: float) -> Belief:
        uu = np.ascontiguousarray(u, dtype=np.float64)
        none = np.zeros(0, dtype=np.int64)
        self._check(PREDICT.run(self.backend)(self.record, uu, float(dt)), none)
        return self.belief

    def update(self, z: FloatArray, idx: FloatArray) -> Belief:
        i, zz = check_idx(idx, z, self.model.n)
        if i.size == 0:
            return self.belief
        i = i.astype(np.int64)
        self._check(UPDATE.run(self.backend)(self.record, np.ascontiguousarray(zz), i), i)
        return self.belief

    @property
    def belief(self) -> Belief:
        return Belief(self.record.x.copy(), self.record.P.copy())
