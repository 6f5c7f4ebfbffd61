"""NEES / NIS on a linear system where the Kalman filter is exactly consistent."""

from __future__ import annotations

import numpy as np
import pytest

from unimoto.harness.output.consistency import (
    binomial_halfwidth,
    chi2_band,
    consistency,
    nees,
    nees_by_group,
    nis,
    state_groups,
)

DT = 0.1
F = np.array([[1.0, DT], [0.0, 1.0]])  # constant velocity
QD = 0.05 * np.array([[DT**3 / 3, DT**2 / 2], [DT**2 / 2, DT]])  # white acceleration
H = np.array([[1.0, 0.0]])  # position measured
R = np.array([[0.2**2]])
P0 = np.diag([0.5**2, 0.3**2])


def kalman_run(rng: np.random.Generator, trials: int, steps: int, r_filter: float = R[0, 0]):
    """Truth drawn from the filter's own model (x0 ~ N(0, P0)): errors (steps x trials x 2),
    P (steps x 2 x 2) after each update, innovations (steps x trials), S (steps,)."""
    x = rng.multivariate_normal(np.zeros(2), P0, size=trials)  # truth
    xh = np.zeros((trials, 2))
    P = P0.copy()
    lq = np.linalg.cholesky(QD)
    errs, Ps, nus, Ss = [], [], [], []
    for _ in range(steps):
        x = x @ F.T + rng.standard_normal((trials, 2)) @ lq.T  # x = F x + w
        z = x[:, 0] + rng.standard_normal(trials) * np.sqrt(R[0, 0])
        xh = xh @ F.T  # x^- = F x
        P = F @ P @ F.T + QD  # P^- = F P F' + Q
        S = float((H @ P @ H.T)[0, 0]) + r_filter  # S = H P H' + R
        nu = z - xh[:, 0]
        K = (P @ H.T)[:, 0] / S  # K = P H' S^-1
        xh = xh + nu[:, None] * K[None, :]
        P = P - np.outer(K, K) * S  # P = P - K S K'
        errs.append(xh - x)
        Ps.append(P.copy())
        nus.append(nu)
        Ss.append(S)
    return np.array(errs), np.array(Ps), np.array(nus), np.array(Ss)


def test_band_is_the_chi_square_quantiles() -> None:
    lo, hi = chi2_band(2)
    # chi2 with 2 dof is exponential with mean 2: F^-1(p) = -2 ln(1 - p)
    assert lo == pytest.approx(-2 * np.log(0.975), rel=1e-12)
    assert hi == pytest.approx(-2 * np.log(0.025), rel=1e-12)


def test_nees_of_a_consistent_filter_is_inside_the_band_95_percent() -> None:
    trials = 4000
    errs, Ps, _, _ = kalman_run(np.random.default_rng(1), trials, 40)
    # independent samples: the last step of every trial
    c = consistency(nees(errs[-1], np.broadcast_to(Ps[-1], (trials, 2, 2))), 2)
    assert c.samples == trials
    assert abs(c.inside - 0.95) <= binomial_halfwidth(0.95, trials)  # 4 sigma: 0.014
    assert abs(c.mean - 2.0) <= 4 * 2.0 / np.sqrt(trials)  # chi2(2): std 2
    assert c.inside + c.above + c.below == pytest.approx(1.0)


def test_nis_of_a_consistent_filter_over_one_run() -> None:
    steps = 20000  # the innovations of the optimal filter are white: binomial is exact
    _, _, nus, Ss = kalman_run(np.random.default_rng(2), 1, steps)
    innov = nus[:, 0:1]
    S = Ss.reshape(-1, 1, 1)
    values, dof = nis(innov, S)
    c = consistency(values, dof)
    assert c.samples == steps
    assert abs(c.inside - 0.95) <= binomial_halfwidth(0.95, steps)  # 4 sigma: 0.0062
    assert abs(c.ratio - 1.0) <= 4 * np.sqrt(2.0 / steps)


def test_an_overconfident_filter_fails_the_band() -> None:
    # the filter believes R is 16 times smaller than it is: NIS far above its band
    _, _, nus, Ss = kalman_run(np.random.default_rng(3), 1, 5000, r_filter=R[0, 0] / 16)
    values, dof = nis(nus[:, 0:1], Ss.reshape(-1, 1, 1))
    c = consistency(values, dof)
    assert c.inside < 0.8 and c.above > 0.15 and c.ratio > 2.0


def test_nis_counts_only_the_channels_measured_at_each_step() -> None:
    innov = np.array([[1.0, np.nan], [1.0, 2.0], [np.nan, np.nan]])
    S = np.array([np.diag([4.0, 9.0])] * 3)
    values, dof = nis(innov, S)
    assert dof.tolist() == [1, 2, 0]
    assert values[0] == pytest.approx(0.25)
    assert values[1] == pytest.approx(0.25 + 4.0 / 9.0)
    assert np.isnan(values[2])


def test_groups_use_the_marginal_covariance() -> None:
    names = ("x", "y", "theta")
    groups = state_groups(names)
    assert groups == {"position": (0, 1), "theta": (2,)}
    err = np.array([[1.0, 1.0, 0.1]])
    P = np.array([[[2.0, 1.0, 0.5], [1.0, 2.0, 0.0], [0.5, 0.0, 0.04]]])
    out = nees_by_group(err, P, groups)
    assert out["theta"].mean == pytest.approx(0.01 / 0.04)
    # [1 1] [[2 1] [1 2]]^-1 [1 1]' = 2/3
    assert out["position"].mean == pytest.approx(2.0 / 3.0)
    assert out["position"].dof == 2.0


def test_a_singular_covariance_gives_nan_not_an_error() -> None:
    v = nees(np.ones((2, 2)), np.array([np.zeros((2, 2)), np.eye(2)]))
    assert np.isnan(v[0]) and v[1] == pytest.approx(2.0)


def test_chi2_ppf_is_scipy_stats_bit_for_bit() -> None:
    from scipy.stats import chi2

    from unimoto.harness.output.consistency import chi2_ppf

    rng = np.random.default_rng(3)
    dof = np.concatenate([np.arange(0.0, 40.0), rng.uniform(0.01, 60.0, 500), [-1.0]])
    for q in (0.0, 0.005, 0.025, 0.5, 0.975, 0.995):
        np.testing.assert_array_equal(chi2_ppf(q, dof), chi2.ppf(q, dof))
