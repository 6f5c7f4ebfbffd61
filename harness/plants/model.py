"""The plant contract, and the `model` plant: the paper's model integrated by RK4.

A plant is the "real" vehicle. Controllers and estimators never see it; the loop
reads its paper-model state and hands it inputs. The MuJoCo plants live in
`harness/plants_mujoco*.py`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.models.base import FloatArray, Model


class Plant(Protocol):
    """The true vehicle.

    model: the paper model whose state this plant reports.
    time: simulated time [s].
    body_names / geoms: the scene for the recording (empty for the model plant).
    """

    model: Model
    body_names: tuple[str, ...]
    geoms: list[GeomVisual]

    @property
    def time(self) -> float: ...

    def reset(self, x0: FloatArray, u0: FloatArray) -> None:
        """Start at paper state x0 (n,), moving as input u0 (m,) makes it move."""

    def advance(self, u: FloatArray, duration: float) -> None:
        """Hold input u (m,) for `duration` seconds (several physics steps)."""

    def state(self) -> FloatArray:
        """The paper-model state (n,) of the true vehicle."""

    def planar_velocity(self) -> FloatArray:
        """(x_dot, y_dot) [m/s] of the point whose (x, y) the state reports."""

    def measured_input(self) -> FloatArray:
        """The input (m,) the vehicle executes now, as its own sensors see it (unicycle:
        wheel-odometry speed and gyro yaw rate; motorcycle: rear-wheel acceleration and
        steering rate). The model plant executes exactly what it was told."""

    def failure(self) -> str | None:
        """None while the run may go on, else why not (e.g. 'roll 1.04 rad > 1 rad').

        A reason that says "not finite" ends the run as `diverged`, any other as `fell`."""

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        """World positions (nbody x 3) and wxyz quaternions (nbody x 4), or None."""


def rk4_step(model: Model, x: FloatArray, u: FloatArray, h: float) -> FloatArray:
    """One classical Runge-Kutta step of x_dot = f(x, u) with u held."""
    k1 = model.f(x, u)
    k2 = model.f(x + 0.5 * h * k1, u)
    k3 = model.f(x + 0.5 * h * k2, u)
    k4 = model.f(x + h * k3, u)
    return np.asarray(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))


class ModelPlant:
    """The paper's model as the plant (what the seed's own simulations did)."""

    def __init__(self, model: Model, *, timestep: float) -> None:
        self.model = model
        self.timestep = timestep
        self.body_names: tuple[str, ...] = ()
        self.geoms: list[GeomVisual] = []
        self._x = np.zeros(model.n)
        self._u = np.zeros(model.m)
        self._t = 0.0

    @property
    def time(self) -> float:
        return self._t

    def reset(self, x0: FloatArray, u0: FloatArray) -> None:
        self._x = np.array(x0, dtype=np.float64)
        self._u = np.array(u0, dtype=np.float64)
        self._t = 0.0

    def advance(self, u: FloatArray, duration: float) -> None:
        self._u = np.array(u, dtype=np.float64)
        steps = max(1, round(duration / self.timestep))
        h = duration / steps
        for _ in range(steps):
            self._x = rk4_step(self.model, self._x, self._u, h)
        self._t += duration

    def state(self) -> FloatArray:
        return self._x.copy()

    def planar_velocity(self) -> FloatArray:
        return np.asarray(self.model.f(self._x, self._u)[:2], dtype=np.float64)

    def measured_input(self) -> FloatArray:
        return self._u.copy()

    def failure(self) -> str | None:
        if not np.all(np.isfinite(self._x)):
            return "state is not finite"
        if self.model.name == "motorcycle":
            phi = self._x[self.model.index("phi")]
            if abs(phi) > 1.0:
                return f"roll {phi:+.2f} rad exceeds 1 rad"
        return None

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        return None
