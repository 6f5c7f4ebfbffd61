"""The two backends of the one source (models/kernel.py) give the same numbers.

Each kernel is run as written (interpreted) and compiled into an entry, at seeded random
points: the results must be equal bit for bit, since both run the same arithmetic and the
primitives that differ (models/primitives.py) call the same routines.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.helpers import COMPILE
from unimoto.models import motorcycle, primitives, unicycle, vehicles
from unimoto.models.kernel import Entry, entry

pytestmark = COMPILE  # every test here runs the compiled backend


def _model_f(code: int, prm: np.ndarray, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    return vehicles.f(code, prm, x, u)


def _model_jacobians(
    code: int, prm: np.ndarray, x: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    return vehicles.jacobians(code, prm, x, u)


def _primitives(x: np.ndarray) -> np.ndarray:
    out = np.empty((len(x), 4))
    for i in range(len(x)):
        out[i, 0] = primitives.tan(x[i])
        out[i, 1] = primitives.arctan2(x[i], 0.5 - x[i])
        out[i, 2] = primitives.arcsin(np.sin(x[i]))
        out[i, 3] = primitives.power(abs(x[i]), 2.0)
    return out


F: Entry = entry(_model_f)
J: Entry = entry(_model_jacobians)
PRIM: Entry = entry(_primitives)

MODELS = {
    "unicycle": unicycle.unicycle_model(),
    "car": unicycle.car_model(),
    "motorcycle": motorcycle.motorcycle_model(),
    "kappa": motorcycle.motorcycle_model(motorcycle.MotorcycleParams(kappa=0.08)),
    "lean_steer": motorcycle.motorcycle_model(
        motorcycle.MotorcycleParams(kappa=0.08, lean_steer=True)
    ),
}


@pytest.mark.parametrize("name", list(MODELS))
def test_model_kernels_equal_on_both_backends(name: str) -> None:
    model = MODELS[name]
    rng = np.random.default_rng(1)
    for _ in range(300):
        x = rng.normal(size=model.n) * 2.0
        if model.n == 7:
            x[3] *= 0.2  # roll
            x[5] = rng.uniform(0.5, 8.0)  # speed
            x[6] *= 0.2  # steering
        u = rng.normal(size=model.m)
        f_py = model.f(x, u)
        A_py, B_py = model.jacobians(x, u)
        np.testing.assert_array_equal(F.run("compiled")(model.code, model.prm, x, u), f_py)
        A, B = J.run("compiled")(model.code, model.prm, x, u)
        np.testing.assert_array_equal(A, A_py)
        np.testing.assert_array_equal(B, B_py)
        np.testing.assert_array_equal(F.run("interpreted")(model.code, model.prm, x, u), f_py)


def test_primitives_equal_numpy_on_both_backends() -> None:
    x = np.random.default_rng(3).uniform(-1.5, 1.5, size=20_000)
    # A float64 scalar's ** is the C library's pow (an array's ** 2 is x * x).
    pow2 = np.array([abs(float(a)) ** 2.0 for a in x])
    want = np.stack([np.tan(x), np.arctan2(x, 0.5 - x), np.arcsin(np.sin(x)), pow2], axis=1)
    np.testing.assert_array_equal(PRIM.run("compiled")(x), want)
    np.testing.assert_array_equal(PRIM.run("interpreted")(x), want)


def _car_fd(x: np.ndarray, u: np.ndarray, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    model = MODELS["car"]
    A = np.stack([(model.f(x + e, u) - model.f(x - e, u)) / (2 * eps) for e in np.eye(3) * eps], 1)
    B = np.stack([(model.f(x, u + e) - model.f(x, u - e)) / (2 * eps) for e in np.eye(2) * eps], 1)
    return A, B


def test_car_jacobians_match_central_differences() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        x, u = rng.normal(size=3), np.array([rng.uniform(0.2, 3.0), rng.uniform(-0.6, 0.6)])
        A, B = MODELS["car"].jacobians(x, u)
        A_fd, B_fd = _car_fd(x, u)
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-8)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-8)
