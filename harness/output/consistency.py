"""Estimator consistency: NEES and NIS against their chi-square bands.

A filter is consistent when its covariance describes its real error. With the true
state known (the harness knows it) the normalized estimation error squared

    NEES_k = e_k' P_k^-1 e_k,   e_k = x_hat_k - x_k (angles wrapped),  P_k the filter's P

is chi-square distributed with n degrees of freedom (n = dim e) for a consistent
linear-Gaussian filter; from the filter alone, the normalized innovation squared

    NIS_k = nu_k' S_k^-1 nu_k,   nu_k = z_k - C x_k^-,   S_k = C P_k^- C' + R

is chi-square with k_z degrees of freedom (the number of channels fused at step k),
and white. The two-sided band at level 0.95 is [F^-1(0.025), F^-1(0.975)] of that
chi-square distribution (Bar-Shalom, Li and Kirubarajan, Sect. 5.4); a consistent
filter has about 95 % of its samples inside it and a mean equal to the dof.

The NEES of successive steps is correlated (the error is a low-pass process), so the
binomial spread of the band fraction, sqrt(p (1 - p) / N), is a lower bound on its
real spread; the NIS of an optimal filter is white and the bound is exact.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import gammaincinv

from unimoto.models.base import FloatArray

BAND_LEVEL = 0.95


def chi2_band(dof: float | np.ndarray, level: float = BAND_LEVEL) -> tuple[FloatArray, FloatArray]:
    """(lo, hi): the two-sided `level` band of chi-square with `dof` degrees of freedom.

    lo = F^-1((1 - level) / 2), hi = F^-1((1 + level) / 2); element-wise for an array dof.
    """
    a = (1.0 - level) / 2.0
    d = np.asarray(dof, dtype=np.float64)
    return chi2_ppf(a, d), chi2_ppf(1.0 - a, d)


def chi2_ppf(q: float, dof: FloatArray) -> FloatArray:
    """F^-1(q) of chi-square with `dof` degrees of freedom (nan where dof <= 0): scipy's
    `stats.chi2.ppf`, 2 gammaincinv(dof / 2, q), without importing scipy.stats (18 MB
    and 0.3 s a process)."""
    d = np.asarray(dof, dtype=np.float64)
    values, where = np.unique(d, return_inverse=True)  # a run has a few distinct dofs
    with np.errstate(invalid="ignore"):
        out = np.where(values > 0.0, 2.0 * gammaincinv(values / 2.0, q), np.nan)
    return np.asarray(out[where].reshape(d.shape))


def binomial_halfwidth(p: float, n: int, *, z: float = 4.0) -> float:
    """z standard deviations of a fraction of n independent Bernoulli(p) samples."""
    return z * math.sqrt(p * (1.0 - p) / max(n, 1))


def normalized_squares(err: FloatArray, cov: FloatArray) -> FloatArray:
    """q_k = err_k' cov_k^-1 err_k (N,) for err (N x k), cov (N x k x k).

    Rows with a non-finite entry, or a covariance that is not positive definite
    (a Cholesky factorization fails), give nan.
    """
    err = np.asarray(err, dtype=np.float64)
    cov = np.asarray(cov, dtype=np.float64)
    N = err.shape[0]
    out = np.full(N, np.nan)
    ok = np.all(np.isfinite(err), axis=1) & np.all(np.isfinite(cov), axis=(1, 2))
    rows = np.flatnonzero(ok)
    if len(rows) == 0:
        return out
    try:  # the whole stack at once; one factor that fails sends it row by row
        c = np.linalg.cholesky(cov[rows])
        w = np.linalg.solve(c, err[rows][..., None])[..., 0]  # cov = c c': |c^-1 err|^2
        out[rows] = np.einsum("ki,ki->k", w, w)
        return out
    except np.linalg.LinAlgError:
        pass
    for k in rows:
        try:
            ck = np.linalg.cholesky(cov[k])
        except np.linalg.LinAlgError:
            continue
        wk = np.linalg.solve(ck, err[k])
        out[k] = float(wk @ wk)
    return out


def nees(err: FloatArray, P: FloatArray, idx: Sequence[int] | None = None) -> FloatArray:
    """NEES (N,) of the estimation error err (N x n) with covariance P (N x n x n).

    idx: a group of states (its marginal: err[:, idx], P[:, idx, idx]); None = all.
    """
    if idx is None:
        return normalized_squares(err, P)
    i = list(idx)
    return normalized_squares(err[:, i], P[:, i][:, :, i])


def nis(innov: FloatArray, S: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """(NIS (N,), dof (N,)) from innovations innov (N x n), nan where a state was not
    measured at that step, and their covariance S (N x n x n) on the measured block.

    A step with no measurement has dof 0 and NIS nan.
    """
    innov = np.asarray(innov, dtype=np.float64)
    S = np.asarray(S, dtype=np.float64)
    N = innov.shape[0]
    measured = np.isfinite(innov)
    dof = measured.sum(axis=1).astype(np.intp)
    out = np.full(N, np.nan)
    # one batch per pattern of measured channels (a slower sensor changes it step to step)
    patterns, which = np.unique(measured, axis=0, return_inverse=True)
    for p, mask in enumerate(patterns):
        i = np.flatnonzero(mask)
        rows = np.flatnonzero(which.reshape(-1) == p)
        if len(i) == 0:
            continue
        out[rows] = normalized_squares(innov[np.ix_(rows, i)], S[rows][:, i][:, :, i])
    return out, dof


@dataclass(frozen=True)
class Consistency:
    """Summary of one normalized-squares series against its chi-square band.

    samples: finite samples used.
    dof: degrees of freedom (their mean when they vary from sample to sample).
    mean: time average of the series; a consistent filter has mean ~ dof.
    ratio: mean / dof (1 for a consistent filter; > 1 overconfident, < 1 pessimistic).
    inside: fraction of samples inside their two-sided `level` band.
    above, below: fractions above and below it (inside + above + below = 1).
    band: (lo, hi) of one sample's band (the band of the mean dof when it varies).
    level: the band's probability (0.95).
    """

    samples: int
    dof: float
    mean: float
    ratio: float
    inside: float
    above: float
    below: float
    band: tuple[float, float]
    level: float

    def as_dict(self) -> dict[str, float | int | list[float]]:
        return {
            "samples": self.samples,
            "dof": self.dof,
            "mean": self.mean,
            "ratio": self.ratio,
            "inside": self.inside,
            "above": self.above,
            "below": self.below,
            "band": list(self.band),
        }


def consistency(
    values: FloatArray, dof: int | np.ndarray, *, level: float = BAND_LEVEL
) -> Consistency:
    """Band fractions and mean of values (N,) with dof (int or (N,) ints, > 0 to count)."""
    v = np.asarray(values, dtype=np.float64)
    d = np.broadcast_to(np.asarray(dof), v.shape)
    ok = np.isfinite(v) & (d > 0)
    n = int(np.count_nonzero(ok))
    if n == 0:
        nan = math.nan
        return Consistency(0, nan, nan, nan, nan, nan, nan, (nan, nan), level)
    v, d = v[ok], d[ok]
    lo, hi = chi2_band(d, level)
    mean_dof = float(np.mean(d))
    blo, bhi = chi2_band(round(mean_dof) if np.all(d == d[0]) else mean_dof, level)
    mean = float(np.mean(v))
    return Consistency(
        samples=n,
        dof=mean_dof,
        mean=mean,
        ratio=mean / mean_dof,
        inside=float(np.mean((v >= lo) & (v <= hi))),
        above=float(np.mean(v > hi)),
        below=float(np.mean(v < lo)),
        band=(float(blo), float(bhi)),
        level=level,
    )


def state_groups(state_names: Sequence[str]) -> dict[str, tuple[int, ...]]:
    """The groups NEES is reported for besides the whole state: the planar position
    (x, y) [m] as one group, every other state alone (each in its own unit)."""
    groups: dict[str, tuple[int, ...]] = {}
    if "x" in state_names and "y" in state_names:
        groups["position"] = (state_names.index("x"), state_names.index("y"))
    for i, name in enumerate(state_names):
        if name not in ("x", "y"):
            groups[name] = (i,)
    return groups


def nees_by_group(
    err: FloatArray, P: FloatArray, groups: Mapping[str, Sequence[int]]
) -> dict[str, Consistency]:
    """Consistency of the NEES of each group of states (its marginal covariance)."""
    return {name: consistency(nees(err, P, idx), len(idx)) for name, idx in groups.items()}
