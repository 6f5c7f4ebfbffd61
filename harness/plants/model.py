"""The `model` plant: the paper's model integrated by RK4 at the physics step.

Its step is written once, as kernels over its record (`ModelRecord`): the plant object runs
them from Python, the loop's compiled step inside one entry.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.harness.plants import failures as fc
from unimoto.harness.plants.base import ROLL_LIMIT_RAD, PlantFailure, plant_kernels
from unimoto.models import vehicles
from unimoto.models.base import MOTORCYCLE, FloatArray, Model, rk4_step
from unimoto.models.kernel import Backend, entry, kernel


class ModelRecord(NamedTuple):
    """The model plant's state: the model's code and parameters (models/vehicles.py), the
    physics step h [s], the roll limit [rad] (the motorcycle's), the state x (n,), the
    input u (m,) held now and the simulated time t (1,) [s], in place."""

    code: int
    prm: FloatArray
    h: float
    roll_limit: float
    x: FloatArray
    u: FloatArray
    t: FloatArray


@kernel
def model_state(p: ModelRecord, x: FloatArray, vel: FloatArray) -> None:
    """x (n,) the state; vel (2,) the planar velocity, the first two rows of f(x, u)."""
    x[:] = p.x
    xd = vehicles.f(p.code, p.prm, p.x, p.u)
    vel[0], vel[1] = xd[0], xd[1]


@kernel
def model_advance(p: ModelRecord, u: FloatArray, duration: float) -> None:
    """Hold u (m,) for `duration` [s]: RK4 steps of at most the physics step h."""
    p.u[:] = u
    steps = max(1, round(duration / p.h))
    h = duration / steps
    x = p.x.copy()
    for _ in range(steps):
        x = vehicles.rk4_step(p.code, p.prm, x, p.u, h)
    p.x[:] = x
    p.t[0] += duration


@kernel
def model_failure(p: ModelRecord) -> tuple[int, float]:
    """(failure code, figure): a non-finite state; the motorcycle's roll beyond roll_limit.
    The model has no contacts."""
    for i in range(len(p.x)):
        if not np.isfinite(p.x[i]):
            return fc.STATE_NOT_FINITE, math.nan
    if p.code == MOTORCYCLE and abs(p.x[3]) > p.roll_limit:
        return fc.ROLL, p.x[3]
    return fc.OK, 0.0


@kernel
def model_poses(p: ModelRecord, pos: FloatArray, quat: FloatArray) -> None:
    """The model has no bodies."""


@kernel
def model_measured_input(p: ModelRecord, out: FloatArray) -> None:
    """out (m,) = the input held now: the model executes exactly what it was told."""
    out[:] = p.u


@kernel
def model_at_limit(p: ModelRecord, out: np.ndarray) -> bool:
    """The paper's model has no actuator limits."""
    return False


plant_kernels(
    ModelRecord,
    at_limit=model_at_limit,
    state=model_state,
    failure=model_failure,
    advance=model_advance,
    poses=model_poses,
    measured_input=model_measured_input,
)


class ModelPlant:
    """The paper's model as the plant (what the seed's own simulations did).

    A built-in model (Model.code >= 0) steps by the kernels above; a model without kernels
    (a test's linear system) by `models.base.rk4_step` of its Python f, from Python only
    (the loop runs built-in models)."""

    def __init__(self, model: Model, *, timestep: float) -> None:
        self.model = model
        self.timestep = timestep
        self.body_names: tuple[str, ...] = ()
        self.geoms: list[GeomVisual] = []
        self.backend: Backend = "compiled"
        self.record = ModelRecord(
            code=model.code,
            prm=model.prm,
            h=timestep,
            roll_limit=ROLL_LIMIT_RAD,
            x=np.zeros(model.n),
            u=np.zeros(model.m),
            t=np.zeros(1),
        )

    @property
    def time(self) -> float:
        return float(self.record.t[0])

    def reset(self, x0: FloatArray, u0: FloatArray) -> None:
        self.record.x[:] = np.asarray(x0, dtype=np.float64)
        self.record.u[:] = np.asarray(u0, dtype=np.float64)
        self.record.t[0] = 0.0

    def advance(self, u: FloatArray, duration: float) -> None:
        uu = np.asarray(u, dtype=np.float64)
        if self.model.code >= 0:
            ADVANCE.run(self.backend)(self.record, uu, float(duration))
            return
        rec = self.record
        rec.u[:] = uu
        steps = max(1, round(duration / rec.h))
        for _ in range(steps):
            rec.x[:] = rk4_step(self.model.f, rec.x, rec.u, duration / steps)
        rec.t[0] += duration

    def state(self) -> FloatArray:
        return self.record.x.copy()

    def planar_velocity(self) -> FloatArray:
        if self.model.code < 0:
            return np.asarray(self.model.f(self.record.x, self.record.u)[:2], dtype=np.float64)
        x, vel = np.empty(self.model.n), np.empty(2)
        STATE.run(self.backend)(self.record, x, vel)
        return vel

    def measured_input(self) -> FloatArray:
        return self.record.u.copy()

    def failure(self) -> PlantFailure | None:
        if self.model.code < 0:
            finite = np.all(np.isfinite(self.record.x))
            return None if finite else fc.plant_failure(fc.STATE_NOT_FINITE, 0.0)
        code, figure = FAILURE.run(self.backend)(self.record)
        return fc.plant_failure(int(code), float(figure))

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        return None

    def at_limit(self) -> np.ndarray | None:
        return None  # the paper's model has no actuator limits


ADVANCE = entry(model_advance)
STATE = entry(model_state)
FAILURE = entry(model_failure)
