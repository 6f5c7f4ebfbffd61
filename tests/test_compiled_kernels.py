"""The compiled kernels against their Python twins (the reference implementation).

Each kernel is compared with the Python function or object it replaces at seeded random
points: results to 1e-12 relative, and the same decisions (Riccati accept / refuse, the
raised rho, the observability verdicts, the flatness guard).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from unimoto.controllers.compiled import riccati as cr
from unimoto.controllers.compiled.flatness import CompiledFlatnessController
from unimoto.controllers.compiled.hinf import CompiledHinfController, CompiledLqrController
from unimoto.controllers.flatness import FlatnessController
from unimoto.controllers.hinf import HinfController, LqrController
from unimoto.controllers.riccati import min_rho, solve_hinf_are
from unimoto.estimators.compiled import observability as cobs
from unimoto.estimators.compiled.ekf import CompiledEKF
from unimoto.estimators.compiled.hinf_kf import CompiledHInfinityKF
from unimoto.estimators.ekf import EKF
from unimoto.estimators.hinf_kf import HInfinityKF
from unimoto.estimators.observability import unobservable_states
from unimoto.models import motorcycle, unicycle
from unimoto.models.belief import Belief
from unimoto.models import vehicles
from unimoto.models.errors import RiccatiInfeasible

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


@pytest.mark.parametrize("kind", ["ekf", "hinf"])
@pytest.mark.parametrize("vehicle", ["unicycle", "motorcycle"])
def test_filters_match(kind: str, vehicle: str) -> None:
    rng = np.random.default_rng(8)
    if vehicle == "unicycle":
        model, idx, x0 = unicycle.unicycle_model(), np.array([0, 1]), np.zeros(3)
    else:
        model = motorcycle.motorcycle_model(motorcycle.MotorcycleParams(lean_steer=True))
        idx, x0 = np.array([0, 1, 4, 5, 6]), np.array([0, 0, 0.1, 0, 0, 4.0, 0])
    n = model.n
    kw = dict(model=model, meas_std=np.full(n, 0.1))
    if kind == "ekf":
        a, b = EKF(**kw), CompiledEKF(**kw)
    else:
        a, b = HInfinityKF(theta=1e-4, **kw), CompiledHInfinityKF(theta=1e-4, **kw)
    for f in (a, b):
        f.reset(x0, 0.25 * np.eye(n))
    for _ in range(200):
        u = rng.normal(size=2) * 0.05 + np.array([1.0, 0.0])
        ba, bb = a.predict(u, 0.01), b.predict(u, 0.01)
        assert rel(bb.x, ba.x) < 1e-11 and rel(bb.P, ba.P) < 1e-11
        z = ba.x[idx] + rng.normal(size=len(idx)) * 0.1
        ba, bb = a.update(z, idx), b.update(z, idx)
        assert rel(bb.x, ba.x) < 1e-11 and rel(bb.P, ba.P) < 1e-11


def test_observability_same_verdicts() -> None:
    rng = np.random.default_rng(9)
    p = motorcycle.MotorcycleParams()
    code, prm = vehicles.encode(motorcycle.motorcycle_model(p))  # type: ignore[misc]
    names = motorcycle.STATE_NAMES
    seen = set()
    for measured in ([0, 1], [0, 1, 4, 5, 6], [2], [0, 1, 3]):
        C = np.eye(7)[measured]
        for _ in range(30):
            x, u = moto_point(rng)
            want = unobservable_states(motorcycle.jacobians(x, u, p.vector())[0], C, names)
            got = cobs.unobservable_at(code, prm, x, u, C, 1e-9)
            assert tuple(n for n, m in zip(names, got, strict=True) if m) == want
            seen.add(want)
    assert len(seen) > 1  # different verdicts were exercised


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
