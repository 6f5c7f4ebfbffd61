"""The nonlinear H-infinity controller and LQR on the kinematic unicycle (RK4 model plant)."""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest
import scipy.linalg

from unimoto.controllers.hinf import HinfController, LqrController, hinf_input
from unimoto.harness.plants.model import ModelPlant
from unimoto.models import motorcycle
from unimoto.models.base import Model
from unimoto.models.belief import Belief
from unimoto.models.errors import RiccatiInfeasible
from unimoto.models.unicycle import unicycle_model

DT = 0.01  # control period [s] (100 Hz)
UNICYCLE = unicycle_model()


class Circle:
    """x_ref = (R sin wt, R (1 - cos wt), wt), w = v / R; u_ref = (v, v / R)."""

    state_names = ("x", "y", "theta")

    def __init__(self, radius: float = 2.0, speed: float = 1.0) -> None:
        self.radius, self.speed, self.w = radius, speed, speed / radius

    def state(self, t):
        R, w = self.radius, self.w
        return np.array([R * math.sin(w * t), R * (1.0 - math.cos(w * t)), w * t])

    def input(self, t):
        return np.array([self.speed, self.w])

    def flat(self, t):
        raise NotImplementedError


class Origin:
    """Regulate to x = 0 with u_ref = 0 (for linear time-invariant models)."""

    def __init__(self, n: int, m: int) -> None:
        self.n, self.m = n, m
        self.state_names = tuple(f"x{i}" for i in range(n))

    def state(self, t):
        return np.zeros(self.n)

    def input(self, t):
        return np.zeros(self.m)

    def flat(self, t):
        raise NotImplementedError


def run(ctrl, ref, model, x0, *, duration, dt=DT, plant_step=DT):
    """Closed loop on the RK4 model plant; returns (t (N,), e (N x n), u (N x m), infos)."""
    plant = ModelPlant(model, timestep=plant_step)
    plant.reset(x0, ref.input(0.0))
    ctrl.reset(ref.input(0.0))
    steps = round(duration / dt)
    t = np.arange(steps) * dt
    e = np.empty((steps, model.n))
    u = np.empty((steps, model.m))
    infos = []
    for k in range(steps):
        x = plant.state()
        e[k] = model.error(x, ref.state(t[k]))
        u[k] = ctrl(t[k], Belief.exact(x), ref)
        infos.append(ctrl.info)
        plant.advance(u[k], dt)
    return t, e, u, infos


def circle_run(ctrl, duration=40.0):
    ref = Circle()
    x0 = ref.state(0.0) + np.array([0.3, -0.3, 0.2])
    return run(ctrl, ref, UNICYCLE, x0, duration=duration)


def late_position_error(t, e, duration=40.0):
    late = t > duration / 2
    return np.linalg.norm(e[late, :2], axis=1)


def unicycle_hinf(**kw):
    opts = {"model": UNICYCLE, "r": 0.1, "rho": 10.0, "q": [10.0, 10.0, 10.0]}
    opts.update(kw)
    return HinfController(**opts)


def test_feedforward_tracks_the_circle():
    ctrl = unicycle_hinf()
    t, e, _u, _ = circle_run(ctrl)
    assert late_position_error(t, e).max() < 1e-4
    assert np.abs(e[t > 20.0, 2]).max() < 1e-4
    st = ctrl.stats()
    assert st.solves == len(t)
    assert st.median_us > 0.0 and math.isfinite(st.median_us)


def test_literal_law_leaves_a_steady_error():
    """docs/mathematics.md: u = -(1/r) B'P e alone keeps about 0.14 m of error on the circle."""
    t, e, _u, _ = circle_run(unicycle_hinf(feedforward=False))
    err = late_position_error(t, e)
    assert err.mean() > 0.05
    assert 0.10 < err.mean() < 0.20  # measured 0.141
    assert err.max() - err.min() < 1e-3  # steady, not decaying


def test_error_mode_raises_at_tiny_rho():
    ctrl = unicycle_hinf(rho=0.5, on_infeasible="error")
    with pytest.raises(RiccatiInfeasible):
        circle_run(ctrl, duration=1.0)
    assert ctrl.stats().infeasible == 1


@pytest.mark.parametrize("mode", ["hold", "raise_rho"])
def test_hold_and_raise_rho_count_and_keep_tracking(mode):
    """rho = 3.3 is feasible at v = 1 (min_rho 3.17) but not while the transient slows the
    vehicle (min_rho ~ sqrt(10) / v)."""
    ctrl = unicycle_hinf(rho=3.3, on_infeasible=mode)
    t, e, _u, infos = circle_run(ctrl)
    st = ctrl.stats()
    flagged = sum(not i.feasible for i in infos)
    assert st.infeasible > 0 and st.infeasible == flagged
    assert late_position_error(t, e).max() < 1e-4
    used = np.array([i.rho_used for i in infos])
    if mode == "hold":
        assert np.all(used == 3.3) and st.rho_used_max == 3.3
    else:
        raised = used[[not i.feasible for i in infos]]
        assert np.all(raised >= 1.5 * 3.3)  # min_rho > 3.3 there, times the margin
        assert st.rho_used_max == raised.max()


def test_hold_without_a_previous_p_raises():
    with pytest.raises(RiccatiInfeasible, match="no P to hold"):
        circle_run(unicycle_hinf(rho=0.5, on_infeasible="hold"), duration=0.1)


def test_lqr_tracks_and_reports_inf():
    ctrl = LqrController(model=UNICYCLE, r=0.1, q=[10.0, 10.0, 10.0])
    t, e, _u, _ = circle_run(ctrl)
    assert late_position_error(t, e).max() < 1e-4
    assert ctrl.stats().rho_used_max == math.inf
    assert ctrl.stats().infeasible == 0


def test_deterministic():
    a = circle_run(unicycle_hinf(rho=3.3), duration=5.0)
    b = circle_run(unicycle_hinf(rho=3.3), duration=5.0)
    np.testing.assert_array_equal(a[1], b[1])
    np.testing.assert_array_equal(a[2], b[2])


def test_scipy_solver_gives_the_same_loop():
    a = circle_run(unicycle_hinf(), duration=5.0)
    b = circle_run(unicycle_hinf(solver="scipy"), duration=5.0)
    np.testing.assert_allclose(b[2], a[2], rtol=0, atol=1e-9)


def test_input_bounds_are_applied():
    ctrl = unicycle_hinf(u_min=[0.0, -0.6], u_max=[1.2, 0.6])
    t, e, u, _ = circle_run(ctrl, duration=10.0)
    assert u[:, 0].max() <= 1.2 and u[:, 0].min() >= 0.0
    assert np.abs(u[:, 1]).max() <= 0.6
    assert np.isclose(u[:, 1].max(), 0.6)  # the bound was active


def linear_model(A, B) -> Model:
    n, m = B.shape

    def f(x, u, A=A, B=B):
        return A @ x + B @ u

    def jac(x, u, A=A, B=B):
        return A, B

    return Model(
        name="linear",
        state_names=tuple(f"x{i}" for i in range(n)),
        input_names=tuple(f"u{i}" for i in range(m)),
        angle_states=(),
        f=f,
        jacobians=jac,
    )


@pytest.mark.parametrize("rho", [math.inf, 5.0])
def test_cost_equals_x0_p_x0_on_an_lti_system(rho):
    """With u = -(1/r) B'P e and eq. 7.102, d/dt(e'Pe) = -e'(Q + PLL'P/rho^2)e, so
    int_0^inf e'(Q + PLL'P/rho^2)e dt = e0'P e0 (for LQR: the state cost alone)."""
    A = np.array([[0.0, 1.0], [2.0, -0.5]])  # unstable
    B = np.array([[0.0], [1.0]])
    q, r = [4.0, 1.0], 0.5
    model = linear_model(A, B)
    ctrl = HinfController(model=model, r=r, rho=rho, q=q, on_infeasible="error")
    x0 = np.array([1.0, -0.5])
    dt = 1e-3
    t, e, _u, _ = run(ctrl, Origin(2, 1), model, x0, duration=15.0, dt=dt, plant_step=dt)
    P = ctrl.P
    assert P is not None
    W = np.diag(q) + (0.0 if math.isinf(rho) else P @ P / rho**2)
    integrand = np.einsum("ki,ij,kj->k", e, W, e)
    cost = float(np.sum(integrand[:-1] + integrand[1:]) * dt / 2)
    assert cost == pytest.approx(
        float(x0 @ P @ x0), rel=2e-3
    )  # ZOH at 1 kHz: O(dt); measured -4e-4
    if math.isinf(rho):
        P_lqr = scipy.linalg.solve_continuous_are(A, B, np.diag(q), np.eye(1) * r / 2)
        np.testing.assert_allclose(P, P_lqr, rtol=1e-9)


def test_any_model_the_law_is_eq_7_27():
    """n = 7, m = 2 (the motorcycle's sizes): u = u_ref - (1/r) B'P e with P from scipy."""
    rng = np.random.default_rng(7)
    A, B = rng.normal(size=(7, 7)), rng.normal(size=(7, 2))
    model = linear_model(A, B)
    ctrl = HinfController(model=model, r=0.1, rho=50.0, q=[10.0] * 7, on_infeasible="error")
    ctrl.reset(np.zeros(2))

    class Ref(Origin):
        def state(self, t):
            return np.full(7, 0.1)

        def input(self, t):
            return np.array([0.3, -0.2])

    x = rng.normal(size=7)
    u = ctrl(0.0, Belief.exact(x), Ref(7, 2))
    Baug = np.hstack([B, np.eye(7)])
    Rw = np.diag([0.05, 0.05] + [-2500.0] * 7)
    P = scipy.linalg.solve_continuous_are(A, Baug, 10.0 * np.eye(7), Rw)
    expected = hinf_input(B, P, x - 0.1, r=0.1, u_ref=np.array([0.3, -0.2]))
    np.testing.assert_allclose(u, expected, rtol=1e-8)
    np.testing.assert_allclose(u, np.array([0.3, -0.2]) - 10.0 * B.T @ P @ (x - 0.1), rtol=1e-8)


@pytest.mark.skipif(
    not hasattr(motorcycle, "motorcycle_model"), reason="motorcycle model not written yet"
)
def test_motorcycle_model_runs_unchanged():
    model = motorcycle.motorcycle_model()
    ctrl = HinfController(model=model, r=0.1, rho=20.0, q=[10.0] * 7, on_infeasible="error")
    ctrl.reset(np.zeros(2))
    x_ref = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 5.0, 0.0])  # upright, straight, 5 m/s
    ref = partial(np.copy, x_ref)

    class Straight:
        state_names = motorcycle.STATE_NAMES

        def state(self, t):
            return ref()

        def input(self, t):
            return np.zeros(2)

        def flat(self, t):
            raise NotImplementedError

    x = x_ref + np.array([0.0, 0.1, 0.0, 0.02, 0.0, 0.0, 0.0])
    u = ctrl(0.0, Belief.exact(x), Straight())
    assert u.shape == (2,) and np.all(np.isfinite(u))
    A, B = model.jacobians(x, np.zeros(2))
    P = ctrl.P
    assert P is not None
    np.testing.assert_allclose(u, -10.0 * B.T @ P @ model.error(x, x_ref), rtol=1e-12)
    assert ctrl.info.feasible and ctrl.info.rho_used == 20.0


def test_constructor_validates():
    with pytest.raises(ValueError, match="q must be 3"):
        unicycle_hinf(q=[1.0, 1.0])
    with pytest.raises(ValueError, match="on_infeasible"):
        unicycle_hinf(on_infeasible="ignore")
    with pytest.raises(ValueError, match="u_max"):
        unicycle_hinf(u_max=[1.0])
    with pytest.raises(ValueError, match="on_infeasible"):
        LqrController(model=UNICYCLE, r=0.1, q=[1.0] * 3, on_infeasible="raise_rho")  # type: ignore[arg-type]
