"""The kernels on both backends, and against independent oracles.

The Riccati solver, the H-infinity / LQR step and the flatness step are one source
(controllers/riccati.py, hinf.py, flatness.py): run compiled and as written (interpreted)
at seeded random points they must agree bit for bit, with the same decisions (accept /
refuse, the check, its figures and message, the raised rho, the held P, the flatness
guard). The oracles are independent: scipy's solve_continuous_are where scipy is right
(its P passes the checks), to 1e-9; the Lyapunov equation's residual; the flatness law
written out with numpy.
The filters' are in tests/test_filter_kernels.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from tests.helpers import COMPILE, moto_point
from unimoto.controllers import riccati
from unimoto.controllers.flatness import FlatnessController
from unimoto.controllers.hinf import HinfController, LqrController
from unimoto.controllers.riccati import min_rho, solve_are, solve_hinf_are
from unimoto.models import motorcycle, unicycle
from unimoto.models.base import Model
from unimoto.models.belief import Belief
from unimoto.models.errors import RiccatiInfeasible
from unimoto.models.kernel import Entry, entry

pytestmark = COMPILE  # every test here runs the compiled backend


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


def _outcome(f, *args, **kw) -> tuple:  # type: ignore[no-untyped-def, type-arg]
    """What a call gave: ("ok", result) or ("refused", check, value, threshold, message)."""
    try:
        return ("ok", f(*args, **kw))
    except RiccatiInfeasible as e:
        return ("refused", e.check, e.value, e.threshold, str(e))


def _same(a: object, b: object) -> bool:
    """Equal bit for bit (arrays, floats with nan, dataclasses and tuples of them)."""
    if isinstance(a, np.ndarray):
        return (
            isinstance(b, np.ndarray)
            and a.shape == b.shape
            and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))
        )
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if hasattr(a, "__dataclass_fields__"):
        return type(a) is type(b) and all(
            _same(getattr(a, k), getattr(b, k))
            for k in a.__dataclass_fields__  # type: ignore[attr-defined]
        )
    return a == b


def scipy_care(A, B, Q, *, r, rho, L=None):  # type: ignore[no-untyped-def]
    """The docs/mathematics.md mapping onto scipy, called raw (no checks)."""
    n, m = B.shape
    if math.isinf(rho):
        return scipy.linalg.solve_continuous_are(A, B, Q, (r / 2.0) * np.eye(m))
    L = np.eye(n) if L is None else L
    R = np.diag(np.r_[np.full(m, r / 2.0), np.full(L.shape[1], -(rho**2))])
    return scipy.linalg.solve_continuous_are(A, np.hstack([B, L]), Q, R)


def test_riccati_backends_equal_and_scipy_where_scipy_is_right() -> None:
    """fast, newton (warm start) and scipy, L = I and a general L, on both backends: the
    same P bit for bit or the same refusal; accepted P equal scipy's to 1e-9 where scipy's
    own P passes the checks."""
    rng = np.random.default_rng(3)
    accepted = refused = oracle = 0
    for i, (A, B, Q, rho) in enumerate(_problems(3, 120)):
        L = rng.normal(size=(A.shape[0], 2)) if i % 4 == 0 else None
        P0 = np.eye(A.shape[0]) if i % 3 else None
        for method in ("fast", "newton", "scipy"):
            kw = dict(r=0.1, rho=rho, L=L, P0=P0, method=method)
            a = _outcome(solve_hinf_are, A, B, Q, backend="interpreted", **kw)
            b = _outcome(solve_hinf_are, A, B, Q, backend="compiled", **kw)
            assert _same(a, b), (i, method, a, b)
            if method != "fast":
                continue
            if a[0] == "ok":
                accepted += 1
                scipy_checked = _outcome(solve_hinf_are, A, B, Q, r=0.1, rho=rho, L=L,
                                         method="scipy")  # fmt: skip
                if scipy_checked[0] == "ok":
                    oracle += 1
                    P_s = scipy_care(A, B, Q, r=0.1, rho=rho, L=L)
                    assert np.linalg.norm(a[1].P - P_s) <= 1e-9 * np.linalg.norm(P_s)
            else:
                refused += 1
    assert accepted > 20 and refused > 20 and oracle > 20  # every branch was exercised


def test_solve_are_backends_equal_on_refusals_of_every_kind() -> None:
    """The general-S solver's refusals (semidefinite, imaginary axis, Schur + Newton) agree."""
    cases = [
        (np.diag([-1.0, 1.0]), np.eye(2), np.diag([0.0, 1.0])),  # semidefinite
        (np.diag([1.0, -2.0]), np.diag([1e-12, 0.0]), np.ones((2, 2))),  # schur+newton
        (np.array([[3.0, 1], [4, 2]]), np.ones((2, 2)), np.array([[-11.0, -5], [-5, -2]])),
    ]
    for A, S, Q in cases:
        a = _outcome(solve_are, A, S, Q, backend="interpreted")
        b = _outcome(solve_are, A, S, Q, backend="compiled")
        assert _same(a, b), (a, b)


def test_min_rho_backends_equal_and_bracket_by_scipy() -> None:
    """The same bisection on both backends; the bound it brackets is scipy's: scipy's P
    at h (1 + 1e-2) passes the checks, scipy's at h / (1 + 2e-3) does not."""
    bracketed = 0
    for A, B, Q, _ in _problems(4, 12):
        kw = dict(r=0.1, lo=0.5, hi=1e3)
        a = _outcome(min_rho, A, B, Q, backend="interpreted", **kw)
        b = _outcome(min_rho, A, B, Q, backend="compiled", **kw)
        assert _same(a, b), (a, b)
        if a[0] == "ok" and a[1] > 0.5:
            h = a[1]
            solve_hinf_are(A, B, Q, r=0.1, rho=h * (1 + 1e-2), method="scipy")
            with pytest.raises(RiccatiInfeasible):
                solve_hinf_are(A, B, Q, r=0.1, rho=h / (1 + 2e-3), method="scipy")
            bracketed += 1
    assert bracketed > 2


def _lyapunov(M: np.ndarray, C: np.ndarray) -> np.ndarray:
    return riccati.lyapunov_kernel(M, C)


LYAPUNOV: Entry = entry(_lyapunov)


def test_lyapunov_backends_equal_and_solve_the_equation() -> None:
    rng = np.random.default_rng(5)
    for n in (3, 7):
        for _ in range(5):
            M = rng.normal(size=(n, n)) - 3.0 * np.eye(n)
            C = rng.normal(size=(n, n))
            C = C + C.T
            X = LYAPUNOV.run("interpreted")(M, C)
            np.testing.assert_array_equal(LYAPUNOV.run("compiled")(M, C), X)
            assert np.linalg.norm(M.T @ X + X @ M - C) < 1e-12 * np.linalg.norm(C) * n


def _step(c: object, t: float, bel: Belief, ref: _Ref) -> tuple[np.ndarray | None, str | None]:
    try:
        return c(t, bel, ref), None  # type: ignore[operator]
    except RiccatiInfeasible as exc:
        return None, str(exc)


def _pair(cls: type, **kw: object) -> tuple[HinfController, HinfController]:
    return cls(backend="interpreted", **kw), cls(backend="compiled", **kw)  # type: ignore[return-value]


@pytest.mark.parametrize("vehicle", ["unicycle", "motorcycle"])
@pytest.mark.parametrize(
    "policy, solver, general_L",
    [("raise_rho", "fast", False), ("hold", "fast", False), ("hold", "newton", False),
     ("raise_rho", "fast", True), ("error", "fast", False)],
)  # fmt: skip
def test_hinf_step_backends_equal(vehicle: str, policy: str, solver: str, general_L: bool) -> None:
    """A run of steps with rho low enough that some are infeasible (rho raised or held, or
    the error raised): the same inputs, P, A, B, rho and feasibility bit for bit, the same
    refusals and messages; a P solved at the step (not held) is scipy's at the rho used, to
    1e-9, where scipy's own P passes the checks."""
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
    n = model.n
    L = rng.normal(size=(n, 2)) if general_L else None
    kw = dict(model=model, r=0.1, rho=rho, q=q, on_infeasible=policy, feedforward_lead=0.005,
              solver=solver, L=L, u_min=[-5.0, -0.5], u_max=[5.0, 0.5])  # fmt: skip
    a, b = _pair(HinfController, **kw)
    a.reset(u0)
    b.reset(u0)
    x = np.zeros(n)
    if n == 7:
        x[5] = 4.0
    raised = oracle = solved = 0
    P_last: np.ndarray | None = None
    for k in range(60):
        x_ref = x + rng.normal(size=n) * 0.05
        ref = _Ref(x_ref, u0 + rng.normal(size=2) * 0.1)
        bel = Belief.exact(x + rng.normal(size=n) * 0.1)
        (ua, ea), (ub, eb) = _step(a, 0.01 * k, bel, ref), _step(b, 0.01 * k, bel, ref)
        assert ea == eb  # the same refusal, message included
        if ea is not None:
            continue
        np.testing.assert_array_equal(ub, ua)
        ia, ib = a.info, b.info
        assert (ia.feasible, ia.rho_used) == (ib.feasible, ib.rho_used)
        for name in ("P", "A", "B"):
            np.testing.assert_array_equal(getattr(ib, name), getattr(ia, name))
        raised += not ia.feasible
        held = P_last is not None and np.array_equal(ia.P, P_last)
        P_last = ia.P.copy()
        solved += not held
        if not held and solver == "fast":  # solved here, at rho_used: scipy where it is right
            try:
                P_s = solve_hinf_are(ia.A, ia.B, a.Q, r=0.1, rho=ia.rho_used, L=L, method="scipy").P
            except RiccatiInfeasible:
                continue
            assert np.linalg.norm(ia.P - P_s) <= 1e-9 * np.linalg.norm(P_s)
            oracle += 1
    sa, sb = a.stats(), b.stats()
    assert (sa.solves, sa.infeasible) == (sb.solves, sb.infeasible)
    assert _same(sa.rho_used_max, sb.rho_used_max)
    if vehicle == "unicycle" and policy != "error":
        assert raised > 0  # the infeasible branch ran
    if vehicle == "unicycle" and solver == "fast" and policy != "error":
        assert oracle > 10  # steps whose P scipy confirms
    assert oracle > 0 or solved == 0 or solver != "fast"


def _linear_model(A: np.ndarray, B: np.ndarray) -> Model:
    n, m = B.shape
    return Model(
        name="linear",
        state_names=tuple(f"x{i}" for i in range(n)),
        input_names=tuple(f"u{i}" for i in range(m)),
        angle_states=(),
        f=lambda x, u: A @ x + B @ u,
        jacobians=lambda x, u: (A, B),
    )


def test_python_model_and_scipy_solver_steps() -> None:
    """A model without kernels goes through `control` (A, B from Python), on both backends
    alike; the scipy solver's Python branch gives the fast solver's input to 1e-9."""
    rng = np.random.default_rng(11)
    A, B = rng.normal(size=(5, 5)), rng.normal(size=(5, 2))
    model = _linear_model(A, B)
    kw = dict(model=model, r=0.1, rho=50.0, q=[10.0] * 5, on_infeasible="hold")
    a, b = _pair(HinfController, **kw)
    c = HinfController(solver="scipy", **kw)  # type: ignore[arg-type]
    for ctl in (a, b, c):
        ctl.reset(np.zeros(2))
    for _ in range(10):
        ref = _Ref(rng.normal(size=5) * 0.1, rng.normal(size=2) * 0.1)
        bel = Belief.exact(rng.normal(size=5))
        ua, ub, uc = a(0.0, bel, ref), b(0.0, bel, ref), c(0.0, bel, ref)
        np.testing.assert_array_equal(ub, ua)
        np.testing.assert_allclose(uc, ua, rtol=1e-9, atol=1e-12)


def test_lqr_and_first_step_refusal() -> None:
    """LQR on both backends alike and equal to u_ref - (1/r) B'P e with scipy's P; a first
    step with no P to hold raises the same error on both."""
    model = unicycle.unicycle_model()
    kw = dict(model=model, r=0.1, q=(10.0, 10.0, 10.0), on_infeasible="hold")
    a, b = _pair(LqrController, **kw)
    ref = _Ref(np.array([0.1, 0.0, 0.2]), np.array([1.0, 0.3]))
    for c in (a, b):
        c.reset(np.array([1.0, 0.3]))
    bel = Belief.exact(np.zeros(3))
    ua = a(0.0, bel, ref)
    np.testing.assert_array_equal(b(0.0, bel, ref), ua)
    A, B = model.jacobians(np.zeros(3), np.array([1.0, 0.3]))
    P = scipy_care(A, B, 10.0 * np.eye(3), r=0.1, rho=math.inf)
    want = ref.u - 10.0 * B.T @ P @ model.error(np.zeros(3), ref.x)
    np.testing.assert_allclose(ua, want, rtol=1e-9)
    for c in (a, b):
        c.reset(np.array([0.0, 0.0]))  # v = 0: not stabilizable
    with pytest.raises(RiccatiInfeasible) as ea:
        a(0.0, bel, ref)
    with pytest.raises(RiccatiInfeasible) as eb:
        b(0.0, bel, ref)
    assert str(ea.value) == str(eb.value) and "no P to hold" in str(ea.value)


def _flat_oracle(x, vel, pos_d, vel_d, acc_d, xi, kp, kd, dt, xi_min):  # type: ignore[no-untyped-def]
    """Eqs. 7.65, 7.51 and the guard written out again: (v, omega, xi_next, singular)."""

    def guard(v):  # type: ignore[no-untyped-def]
        return (v, False) if abs(v) >= xi_min else ((1.0 if v >= 0 else -1.0) * xi_min, True)

    xi, s0 = guard(xi)
    th = x[2]
    if vel is None:
        vel = xi * np.array([np.cos(th), np.sin(th)])
    u1, u2 = acc_d + kp * (pos_d - x[:2]) + kd * (vel_d - vel)
    alpha = u1 * np.cos(th) + u2 * np.sin(th)
    omega = (u2 * np.cos(th) - u1 * np.sin(th)) / xi
    xn, s1 = guard(xi + dt * alpha)
    return 0.5 * (xi + xn), omega, xn, s0 or s1


def test_flatness_step_backends_equal_and_the_law() -> None:
    rng = np.random.default_rng(7)
    a = FlatnessController(dt=0.01, xi_min=0.1, backend="interpreted")
    b = FlatnessController(dt=0.01, xi_min=0.1, backend="compiled")
    for c in (a, b):
        c.reset(np.array([0.12, 0.0]))
    singular = 0
    for k in range(200):
        ref = _Ref(rng.normal(size=3), rng.normal(size=2) * 0.3)
        vel = rng.normal(size=2) if k % 2 else None
        bel = Belief.exact(rng.normal(size=3) * 0.2, velocity=vel)
        xi0 = a.xi
        ua = a(0.0, bel, ref)
        np.testing.assert_array_equal(b(0.0, bel, ref), ua)
        assert a.info.singular == b.info.singular and a.xi == b.xi
        pos_d, vel_d, acc_d = ref.flat(0.0)
        v, w, xn, sing = _flat_oracle(bel.x, vel, pos_d, vel_d, acc_d, xi0, a.kp, a.kd, 0.01, 0.1)
        np.testing.assert_allclose(ua, [v, w], rtol=1e-12, atol=1e-12)
        assert sing == a.info.singular and abs(a.xi - xn) <= 1e-12 * max(1.0, abs(xn))
        singular += a.info.singular
    assert a.singular_events() == b.singular_events() == singular and singular > 0


def test_riccati_compiled_faster_than_interpreted() -> None:
    """Not a timing claim for the benchmark; the compiled solve must not be slower."""
    import time

    A, B, Q, _ = _problems(10, 2)[1]
    solve_hinf_are(A, B, Q, r=0.1, rho=math.inf, backend="compiled")
    times = []
    for backend in ("compiled", "interpreted"):
        t0 = time.perf_counter()
        for _ in range(100):
            _outcome(solve_hinf_are, A, B, Q, r=0.1, rho=10.0, backend=backend)
        times.append(time.perf_counter() - t0)
    assert times[0] < times[1]
