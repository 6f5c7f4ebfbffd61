"""The compiled kernels against their Python twins (the reference implementation).

Each kernel is compared with the Python function or object it replaces at seeded random
points: results to 1e-12 relative, and the same decisions (Riccati accept / refuse, the
raised rho, the observability verdicts, the flatness guard).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.filterpy_oracle import FilterpyEKF
from unimoto.controllers.compiled import riccati as cr
from unimoto.controllers.compiled.flatness import CompiledFlatnessController
from unimoto.controllers.compiled.hinf import CompiledHinfController, CompiledLqrController
from unimoto.controllers.flatness import FlatnessController
from unimoto.controllers.hinf import HinfController, LqrController
from unimoto.controllers.riccati import min_rho, solve_hinf_are
from unimoto.estimators import hinf_kf
from unimoto.estimators import observability as obs
from unimoto.estimators.ekf import EKF
from unimoto.estimators.hinf_kf import HInfinityKF
from unimoto.estimators.observability import unobservable_states
from unimoto.models import motorcycle, unicycle, vehicles
from unimoto.models.belief import Belief
from unimoto.models.errors import EstimatorError, RiccatiInfeasible

TOL = 1e-12
MOTO_PARAMS = (
    motorcycle.MotorcycleParams(),
    motorcycle.MotorcycleParams(kappa=0.08),
    motorcycle.MotorcycleParams(kappa=0.08, lean_steer=True),
)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))


def moto_point(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    x = rng.normal(size=7) * np.array([5, 5, 2, 0.3, 0.5, 1, 0.2])
    x[5] = rng.uniform(0.5, 8.0)
    return x, rng.normal(size=2)


class _Ref:
    """A reference with fixed values (what TabulatedReference returns)."""

    state_names = ("x", "y", "theta")

    def __init__(self, x: np.ndarray, u: np.ndarray) -> None:
        self.x, self.u = x, u

    def state(self, t: float) -> np.ndarray:
        return self.x.copy()

    def input(self, t: float) -> np.ndarray:
        return self.u.copy()

    def flat(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.x[:2].copy(), self.u.copy(), 0.1 * self.u


def _problems(seed: int, count: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """Unicycle and motorcycle linearizations with rho spread over feasible and infeasible."""
    rng = np.random.default_rng(seed)
    p = motorcycle.MotorcycleParams()
    out = []
    for i in range(count):
        if i % 2 == 0:
            x = np.array([0.0, 0.0, rng.uniform(-3, 3)])
            A, B = unicycle.jacobians(x, np.array([rng.uniform(0.0, 2.0), rng.uniform(-1, 1)]))
        else:
            x, u = moto_point(rng)
            A, B = motorcycle.jacobians(x, 0.3 * u, p.vector())
        Q = np.diag(rng.uniform(1.0, 10.0, size=A.shape[0]))
        out.append((A, B, Q, float(np.exp(rng.uniform(np.log(0.3), np.log(30.0))))))
    return out


def test_riccati_same_p_and_same_decisions() -> None:
    accepted = refused = 0
    for A, B, Q, rho in _problems(3, 160):
        status, P = cr.solve_are(A, B, Q, r=0.1, rho=rho)
        try:
            ref = solve_hinf_are(A, B, Q, r=0.1, rho=rho).P
        except RiccatiInfeasible:
            ref = None
        assert (status == cr.OK) == (ref is not None), (rho, status)
        if ref is not None:
            accepted += 1
            assert rel(P, ref) < TOL
        else:
            refused += 1
    assert accepted > 20 and refused > 20  # both branches were exercised


def test_min_rho_same_bisection() -> None:
    for A, B, Q, _ in _problems(4, 12):
        try:
            want: float | None = min_rho(A, B, Q, r=0.1, lo=0.5, hi=1e3)
        except RiccatiInfeasible:
            want = None
        found, got = cr.min_rho(A, B, Q, 0.1, 0.5, 1e3, 1e-3, cr.RULES)
        assert found == (want is not None)
        if want is not None:
            assert abs(got - want) <= TOL * want


def test_lyapunov_newton_match_python() -> None:
    from unimoto.controllers import riccati as pr

    rng = np.random.default_rng(5)
    for n in (3, 7):
        M = rng.normal(size=(n, n)) - 3.0 * np.eye(n)
        C = rng.normal(size=(n, n))
        C = C + C.T
        assert rel(cr.lyapunov(M, C), pr.lyapunov(M, C)) < 1e-10


def _step(c: object, t: float, bel: Belief, ref: _Ref) -> tuple[np.ndarray | None, str | None]:
    try:
        return c(t, bel, ref), None  # type: ignore[operator]
    except RiccatiInfeasible as exc:
        return None, str(exc)


@pytest.mark.parametrize("vehicle", ["unicycle", "motorcycle"])
@pytest.mark.parametrize("policy", ["raise_rho", "hold"])
def test_hinf_step_matches_controller(vehicle: str, policy: str) -> None:
    """A run of steps with rho low enough that some are infeasible (rho raised or held)."""
    rng = np.random.default_rng(6)
    if vehicle == "unicycle":
        model = unicycle.unicycle_model()
        # rho 1 is infeasible at every step (raised each time); at 5 about half the steps
        # are (held, once there is a P)
        rho = 1.0 if policy == "raise_rho" else 5.0
        q, u0 = (10.0, 10.0, 10.0), np.array([1.0, 0.2])
    else:
        model = motorcycle.motorcycle_model(motorcycle.MotorcycleParams(kappa=0.05))
        q, rho, u0 = (10.0, 10.0, 10.0, 10.0, 1.0, 1.0, 1.0), 3.0, np.array([0.0, 0.0])
    kw = dict(model=model, r=0.1, rho=rho, q=q, on_infeasible=policy, feedforward_lead=0.005)
    a, b = HinfController(**kw), CompiledHinfController(**kw)
    a.reset(u0)
    b.reset(u0)
    n = model.n
    x = np.zeros(n)
    if n == 7:
        x[5] = 4.0
    raised = 0
    for k in range(60):
        x_ref = x + rng.normal(size=n) * 0.05
        ref = _Ref(x_ref, u0 + rng.normal(size=2) * 0.1)
        bel = Belief.exact(x + rng.normal(size=n) * 0.1)
        (ua, ea), (ub, eb) = _step(a, 0.01 * k, bel, ref), _step(b, 0.01 * k, bel, ref)
        assert ea == eb  # the same refusal (hold with no P yet), message included
        if ea is not None:
            continue
        assert np.array_equal(ub, ua)
        assert a.info.feasible == b.info.feasible
        assert a.info.rho_used == b.info.rho_used
        raised += not a.info.feasible
    sa, sb = a.stats(), b.stats()
    assert (sa.solves, sa.infeasible) == (sb.solves, sb.infeasible)
    assert sa.rho_used_max == sb.rho_used_max or (
        math.isnan(sa.rho_used_max) and math.isnan(sb.rho_used_max)
    )
    if vehicle == "unicycle":
        assert raised > 0  # the infeasible branch ran


def test_lqr_and_first_step_refusal_delegate() -> None:
    """LQR compiled equals LQR; a first step with no P to hold raises the Python error."""
    model = unicycle.unicycle_model()
    kw = dict(model=model, r=0.1, q=(10.0, 10.0, 10.0), on_infeasible="hold")
    a, b = LqrController(**kw), CompiledLqrController(**kw)
    ref = _Ref(np.array([0.1, 0.0, 0.2]), np.array([1.0, 0.3]))
    for c in (a, b):
        c.reset(np.array([1.0, 0.3]))
    bel = Belief.exact(np.zeros(3))
    assert rel(b(0.0, bel, ref), a(0.0, bel, ref)) < 1e-12
    for c in (a, b):
        c.reset(np.array([0.0, 0.0]))  # v = 0: not stabilizable
    with pytest.raises(RiccatiInfeasible) as ea:
        a(0.0, bel, ref)
    with pytest.raises(RiccatiInfeasible) as eb:
        b(0.0, bel, ref)
    assert str(ea.value) == str(eb.value)


def test_flatness_step_matches_controller() -> None:
    rng = np.random.default_rng(7)
    a = FlatnessController(dt=0.01, xi_min=0.1)
    b = CompiledFlatnessController(dt=0.01, xi_min=0.1)
    for c in (a, b):
        c.reset(np.array([0.12, 0.0]))
    singular = 0
    for k in range(200):
        ref = _Ref(rng.normal(size=3), rng.normal(size=2) * 0.3)
        vel = rng.normal(size=2) if k % 2 else None
        bel = Belief.exact(rng.normal(size=3) * 0.2, velocity=vel)
        assert rel(b(0.0, bel, ref), a(0.0, bel, ref)) < TOL
        assert a.info.singular == b.info.singular
        singular += a.info.singular
    assert a.singular_events() == b.singular_events() and singular > 0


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


@pytest.mark.parametrize("backend", ["compiled", "interpreted"])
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


def test_riccati_faster_than_python() -> None:
    """Not a timing claim for the benchmark; the compiled solve must not be slower."""
    import time

    A, B, Q, _ = _problems(10, 2)[1]
    cr.solve_are(A, B, Q, r=0.1, rho=math.inf)
    t0 = time.perf_counter()
    for _ in range(200):
        cr.solve_are(A, B, Q, r=0.1, rho=10.0)
    t1 = time.perf_counter()
    for _ in range(200):
        try:
            solve_hinf_are(A, B, Q, r=0.1, rho=10.0)
        except RiccatiInfeasible:
            pass
    t2 = time.perf_counter()
    assert t1 - t0 < t2 - t1
