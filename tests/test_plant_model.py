"""The paper-model plant (RK4 on eq. 7.1): exact circle, fourth-order convergence."""

from __future__ import annotations

import numpy as np

from unimoto.harness.plants.base import PlantFailure
from unimoto.harness.plants.model import ModelPlant
from unimoto.models.base import rk4_step
from unimoto.models.unicycle import unicycle_model

V, OMEGA = 1.0, 0.5  # [m/s], [rad/s]


def exact_circle(x0: np.ndarray, t: float) -> np.ndarray:
    """Closed-form solution of eq. 7.1 for constant (V, OMEGA) from x0 (3,)."""
    th0 = x0[2]
    th = th0 + OMEGA * t
    r = V / OMEGA
    return np.array(
        [x0[0] + r * (np.sin(th) - np.sin(th0)), x0[1] - r * (np.cos(th) - np.cos(th0)), th]
    )


def final_error(timestep: float, duration: float = 20.0, control_dt: float = 0.5) -> float:
    plant = ModelPlant(unicycle_model(), timestep=timestep)
    x0 = np.array([0.3, -1.2, 0.8])
    plant.reset(x0, np.array([V, OMEGA]))
    for _ in range(round(duration / control_dt)):
        plant.advance(np.array([V, OMEGA]), control_dt)
    return float(np.max(np.abs(plant.state() - exact_circle(x0, plant.time))))


def test_model_plant_follows_the_exact_circle() -> None:
    plant = ModelPlant(unicycle_model(), timestep=0.001)
    x0 = np.array([0.3, -1.2, 0.8])
    u = np.array([V, OMEGA])
    plant.reset(x0, u)
    worst = 0.0
    for _ in range(400):  # 4 s in control steps of 10 ms
        plant.advance(u, 0.01)
        worst = max(worst, float(np.max(np.abs(plant.state() - exact_circle(x0, plant.time)))))
    assert worst < 1e-9, f"max deviation from the circle {worst:.2e}"
    assert abs(plant.time - 4.0) < 1e-12
    th = plant.state()[2]
    np.testing.assert_allclose(plant.planar_velocity(), V * np.array([np.cos(th), np.sin(th)]))
    assert plant.failure() is None and plant.body_poses() is None


def test_rk4_error_drops_sixteen_fold_when_the_step_halves() -> None:
    coarse, fine = final_error(0.1), final_error(0.05)
    ratio = coarse / fine
    assert 14.0 < ratio < 18.0, f"error {coarse:.2e} -> {fine:.2e}: ratio {ratio:.2f} (want ~16)"


def test_advance_splits_an_uneven_duration_into_equal_steps() -> None:
    model = unicycle_model()
    plant = ModelPlant(model, timestep=0.004)
    x0 = np.array([0.0, 0.0, 0.1])
    u = np.array([V, OMEGA])
    plant.reset(x0, u)
    plant.advance(u, 0.01)  # round(0.01 / 0.004) = 2 steps of 5 ms
    x = x0.copy()
    for _ in range(2):
        x = rk4_step(model.f, x, u, 0.005)
    assert np.array_equal(plant.state(), x)


def test_reset_restarts_the_clock_and_the_state() -> None:
    plant = ModelPlant(unicycle_model(), timestep=0.01)
    plant.reset(np.zeros(3), np.array([V, OMEGA]))
    plant.advance(np.array([V, OMEGA]), 1.0)
    first = plant.state()
    plant.reset(np.zeros(3), np.array([V, OMEGA]))
    assert plant.time == 0.0 and np.array_equal(plant.state(), np.zeros(3))
    plant.advance(np.array([V, OMEGA]), 1.0)
    assert np.array_equal(plant.state(), first)


def test_failure_on_non_finite_state() -> None:
    plant = ModelPlant(unicycle_model(), timestep=0.01)
    plant.reset(np.array([0.0, np.nan, 0.0]), np.zeros(2))
    assert plant.failure() == PlantFailure("diverged", "state is not finite")
