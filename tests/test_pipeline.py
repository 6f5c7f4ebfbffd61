"""The one pipeline: both backends, the fused step and the staged one, failures at their step.

A run on the compiled backend and on the interpreted one runs the same kernels: every array
and figure must be equal. A run with a plugin runs the same stage kernels one by one: a
plugin that only calls the built-in controller must give the built-in run's arrays. A run
that fails is simulated once, to the step where it fails.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
import pytest

import unimoto
from tests.helpers import BACKENDS, COMPILE
from unimoto.harness.build import build
from unimoto.harness.loop import simulate
from unimoto.harness.scenario import load_named

ARRAYS = ("t", "x", "x_ref", "u", "u_ref", "vel", "rho_used", "feasible", "singular", "x_hat",
          "vel_hat", "P_hat", "x_prior", "P_prior", "z_meas", "P_ctrl", "A_lin", "B_lin",
          "at_limit", "body_pos", "body_quat")  # fmt: skip


def assert_same_arrays(a: Any, b: Any, *, shared_only: bool = False) -> None:
    """Every array equal; shared_only: those both runs keep (a plugin controller's run keeps
    no Riccati rows: the harness cannot see its Q)."""
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        if shared_only and (x is None or y is None):
            continue
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)


def figures(m: dict[str, Any]) -> dict[str, Any]:
    """The metrics without what depends on time or on how the run was made."""
    drop = {"wall_time_s", "timing", "provenance", "backend", "pipeline", "riccati", "plugins"}
    return {k: v for k, v in m.items() if k not in drop}


CASES = {
    "unicycle_circle": ["duration=4.0"],  # MuJoCo robot, H-infinity, no filter
    "unicycle_flat_circle_ekf": ["duration=4.0"],  # flatness with the EKF
    "motorcycle_lane_change": ["duration=3.0"],  # MuJoCo bike, H-infinity KF
    "unicycle_circle_onref_model": ["duration=3.0"],  # the model plant
}


@COMPILE
@pytest.mark.parametrize("name", list(CASES))
def test_compiled_and_interpreted_runs_are_equal(name: str) -> None:
    c = unimoto.run(name, overrides=CASES[name], backend="compiled")
    i = unimoto.run(name, overrides=CASES[name], backend="interpreted")
    assert c.metrics["backend"] == "compiled" and i.metrics["backend"] == "interpreted"
    assert c.metrics["pipeline"] == i.metrics["pipeline"] == "fused"
    assert_same_arrays(c.arrays, i.arrays)
    assert figures(c.metrics) == figures(i.metrics)


class _Wrapped:
    """A plugin controller that asks the built-in controller it wraps: the staged pipeline."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def reset(self, u0: np.ndarray) -> None:
        self.inner.reset(u0)

    def __call__(self, t: float, belief: Any, ref: Any) -> np.ndarray:
        return np.asarray(self.inner(t, belief, ref))

    @property
    def info(self) -> Any:
        return self.inner.info


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_plugin_between_the_stages_gives_the_fused_run(backend: str) -> None:
    scn = load_named("unicycle_hinf_hinfkf", ["duration=3.0"])
    fused = unimoto.run(scn, backend=backend)
    inner = build(scn).controller
    staged = unimoto.run(scn, controller=_Wrapped(inner), backend=backend)
    assert staged.metrics["pipeline"] == "staged"
    assert_same_arrays(fused.arrays, staged.arrays, shared_only=True)
    assert figures(fused.metrics)["rmse"] == figures(staged.metrics)["rmse"]


def test_a_failing_run_is_simulated_once_to_its_failure() -> None:
    """The xy-only bike diverges (MuJoCo's bad-control warning, 2.47 s on AVX-512 CPUs and
    2.48 s on AVX2 ones: the fall amplifies the last digits). Its physics steps are counted
    by MuJoCo's control callback: one simulation from t = 0 to the failing sample, no
    rerun, no step past it."""
    scn = load_named("motorcycle_xy_only", [])
    setup = build(scn)
    m = setup.plant.mjmodel  # type: ignore[attr-defined]
    steps: list[float] = []
    mujoco.set_mjcb_control(lambda _m, d: steps.append(d.time))
    try:
        loop = simulate(scn, setup, backend="interpreted")
    finally:
        mujoco.set_mjcb_control(None)
    assert loop.status == "diverged" and loop.failure is not None
    t = loop.failure.t
    assert 0.0 < t < scn.duration
    # the callback also runs in the reset's mj_forward, at t = 0
    assert np.all(np.diff(steps) >= 0)  # never restarted from t = 0
    assert len(set(steps)) == round(t / m.opt.timestep)  # once, to the failure
    assert abs(setup.plant.time - t) < 1e-9  # type: ignore[attr-defined]
    assert len(loop.arrays.t) == round(t * scn.controller.rate_hz) + 1


def test_a_kernel_that_raises_is_an_error_not_a_status() -> None:
    scn = load_named("unicycle_circle", ["duration=1.0"])
    setup = build(scn)
    setup.plant.record = setup.plant.record._replace(i0=10**6)  # type: ignore[attr-defined]
    with pytest.raises(IndexError):
        simulate(scn, setup, backend="interpreted")
