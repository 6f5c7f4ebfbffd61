"""The `model` plant: the paper's model integrated by RK4 at the physics step."""

from __future__ import annotations

import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.harness.plants.base import ROLL_LIMIT_RAD, PlantFailure
from unimoto.models.base import FloatArray, Model, rk4_step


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
            self._x = rk4_step(self.model.f, self._x, self._u, h)
        self._t += duration

    def state(self) -> FloatArray:
        return self._x.copy()

    def planar_velocity(self) -> FloatArray:
        return np.asarray(self.model.f(self._x, self._u)[:2], dtype=np.float64)

    def measured_input(self) -> FloatArray:
        return self._u.copy()

    def failure(self) -> PlantFailure | None:
        if not np.all(np.isfinite(self._x)):
            return PlantFailure("diverged", "state is not finite")
        if self.model.name == "motorcycle":
            phi = self._x[self.model.index("phi")]
            if abs(phi) > ROLL_LIMIT_RAD:
                return PlantFailure("fell", f"roll {phi:+.2f} rad exceeds 1 rad")
        return None

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        return None

    def at_limit(self) -> np.ndarray | None:
        return None  # the paper's model has no actuator limits
