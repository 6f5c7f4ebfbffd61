"""The filters' kernels on both backends, and against filterpy (the oracle).

The EKF and the H-infinity KF compiled and interpreted give the same bits over seeded
predict / update steps, the EKF equals filterpy's ExtendedKalmanFilter, the refusals are
the same codes, and numba's and numpy's SVD give the same observability verdicts.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.filterpy_oracle import FilterpyEKF
from tests.helpers import BACKENDS, COMPILE, moto_point
from unimoto.estimators import hinf_kf
from unimoto.estimators import observability as obs
from unimoto.estimators.ekf import EKF
from unimoto.estimators.hinf_kf import HInfinityKF
from unimoto.estimators.observability import unobservable_states
from unimoto.models import motorcycle, unicycle, vehicles
from unimoto.models.errors import EstimatorError

pytestmark = COMPILE  # every test here runs the compiled backend

TOL = 1e-12


def rel(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def _filter_case(vehicle: str) -> tuple[object, np.ndarray, np.ndarray]:
    if vehicle == "unicycle":
        return unicycle.unicycle_model(), np.array([0, 1]), np.zeros(3)
    model = motorcycle.motorcycle_model(motorcycle.MotorcycleParams(lean_steer=True))
    return model, np.array([0, 1, 4, 5, 6]), np.array([0, 0, 0.1, 0, 0, 4.0, 0])


@pytest.mark.parametrize("kind", ["ekf", "hinf"])
@pytest.mark.parametrize("vehicle", ["unicycle", "motorcycle"])
def test_filters_same_bits_on_both_backends(kind: str, vehicle: str) -> None:
    """The filters' kernels compiled and run as written give the same beliefs, bit for bit."""
    rng = np.random.default_rng(8)
    model, idx, x0 = _filter_case(vehicle)
    n = model.n  # type: ignore[attr-defined]
    kw = dict(model=model, meas_std=np.full(n, 0.1))
    make = EKF if kind == "ekf" else lambda **k: HInfinityKF(theta=1e-4, **k)
    a, b = make(backend="interpreted", **kw), make(backend="compiled", **kw)
    for f in (a, b):
        f.reset(x0, 0.25 * np.eye(n))
    for k in range(200):
        u = rng.normal(size=2) * 0.05 + np.array([1.0, 0.0])
        ba, bb = a.predict(u, 0.01), b.predict(u, 0.01)
        np.testing.assert_array_equal(bb.x, ba.x)
        np.testing.assert_array_equal(bb.P, ba.P)
        i = idx if k % 3 else idx[::-1]
        z = ba.x[i] + rng.normal(size=len(i)) * 0.1
        ba, bb = a.update(z, i), b.update(z, i)
        np.testing.assert_array_equal(bb.x, ba.x)
        np.testing.assert_array_equal(bb.P, ba.P)


@pytest.mark.parametrize("vehicle", ["unicycle", "motorcycle"])
def test_ekf_equals_filterpy_on_both_vehicles(vehicle: str) -> None:
    """The EKF (compiled) against filterpy's ExtendedKalmanFilter (the oracle), to 1e-12."""
    rng = np.random.default_rng(18)
    model, idx, x0 = _filter_case(vehicle)
    n = model.n  # type: ignore[attr-defined]
    std, q = np.full(n, 0.1), np.full(n, 0.05)
    ekf = EKF(model=model, meas_std=std, process_var=q)  # type: ignore[arg-type]
    oracle = FilterpyEKF(model, std, q)  # type: ignore[arg-type]
    ekf.reset(x0, 0.25 * np.eye(n))
    oracle.reset(x0, 0.25 * np.eye(n))
    for _ in range(200):
        u = rng.normal(size=2) * 0.05 + np.array([1.0, 0.0])
        b = ekf.predict(u, 0.01)
        oracle.predict(u, 0.01)
        assert rel(b.x, oracle.x) < TOL and rel(b.P, oracle.P) < TOL
        z = b.x[idx] + rng.normal(size=len(idx)) * 0.1
        b = ekf.update(z, idx)
        oracle.update(z, idx)
        assert rel(b.x, oracle.x) < TOL and rel(b.P, oracle.P) < TOL


@pytest.mark.parametrize("backend", BACKENDS)
def test_hinf_refusals_are_the_same_codes_on_both_backends(backend: str) -> None:
    """A theta too large at run time and a singular D: the kernels' codes, the object's
    messages, on either backend."""
    model = unicycle.unicycle_model()
    hkf = HInfinityKF(model=model, meas_std=np.full(3, 0.05), theta=5.0, process_var=1.0,
                      backend=backend)  # type: ignore[arg-type]  # fmt: skip
    hkf.reset(np.zeros(3), np.eye(3) * 0.1)
    with pytest.raises(EstimatorError, match="theta=5 is too large \\(at run time\\)"):
        for _ in range(200):
            hkf.predict(np.array([1.0, 0.2]), 0.01)
            hkf.update(np.zeros(2), np.array([0, 1]))
    # P^- = -R / C^2 (a covariance that has run off) makes I + C'R^-1 C P^- exactly 0.
    C, R, W = np.array([[2.0]]), np.array([[4.0]]), np.eye(1)
    status, _, _, _ = hinf_kf.gain_update(np.zeros(1), -np.eye(1), np.zeros(1), C, R, 0.0, W)
    assert status == hinf_kf.SINGULAR_D


def test_observability_same_verdicts_on_both_backends() -> None:
    """numba's SVD (compiled) and numpy's (interpreted) give the same verdicts of the rank
    test, which the Python function on the model's Jacobian gives too."""
    rng = np.random.default_rng(9)
    p = motorcycle.MotorcycleParams()
    code, prm = vehicles.encode(motorcycle.motorcycle_model(p))  # type: ignore[misc]
    names = motorcycle.STATE_NAMES
    at_c, at_i = obs.UNOBSERVABLE_AT.run("compiled"), obs.UNOBSERVABLE_AT.run("interpreted")
    seen = set()
    for measured in ([0, 1], [0, 1, 4, 5, 6], [2], [0, 1, 3]):
        C = np.eye(7)[measured]
        for _ in range(30):
            x, u = moto_point(rng)
            want = unobservable_states(motorcycle.jacobians(x, u, p.vector())[0], C, names)
            for at in (at_c, at_i):
                got = at(code, prm, x, u, C, 1e-9)
                assert tuple(n for n, m in zip(names, got, strict=True) if m) == want
            seen.add(want)
    assert len(seen) > 1  # different verdicts were exercised
    # random sparse systems: the same verdicts, and the same rank, by both SVDs
    for _ in range(200):
        A = rng.standard_normal((5, 5)) * (rng.random((5, 5)) < 0.35)
        C = rng.standard_normal((2, 5)) * (rng.random((2, 5)) < 0.5)
        if not np.any(C):
            continue
        np.testing.assert_array_equal(
            obs.UNOBSERVABLE.run("compiled")(A, C, 1e-9),
            obs.UNOBSERVABLE.run("interpreted")(A, C, 1e-9),
        )
        keep_c = obs.SVD.run("compiled")(A, C, 1e-9)[1]
        keep_i = obs.SVD.run("interpreted")(A, C, 1e-9)[1]
        np.testing.assert_array_equal(keep_c, keep_i)
