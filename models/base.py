"""What every vehicle model shares: the `Model` bundle and angle wrapping.

A model is a set of pure functions over numpy arrays with its parameters bound
(``functools.partial``). Controllers and estimators only see this bundle, so the
same H-infinity controller serves the unicycle and the motorcycle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# The kernel code of each built-in model (models/vehicles.py dispatches on it) and the
# length of every model's parameter vector.
UNICYCLE = 0
MOTORCYCLE = 1
CAR = 2
N_PRM = 6


def wrap_angle(a: FloatArray | float) -> FloatArray:
    """Wrap angles to [-pi, pi)."""
    return np.asarray((np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def rk4_step(
    f: Callable[[FloatArray, FloatArray], FloatArray], x: FloatArray, u: FloatArray, h: float
) -> FloatArray:
    """One classical Runge-Kutta step of x_dot = f(x, u) over h [s] with u held."""
    k1 = f(x, u)
    k2 = f(x + 0.5 * h * k1, u)
    k3 = f(x + 0.5 * h * k2, u)
    k4 = f(x + h * k3, u)
    return np.asarray(x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4))


@dataclass(frozen=True)
class Model:
    """A continuous-time model x_dot = f(x, u) with analytic Jacobians.

    Attributes:
      name: short identifier ("unicycle", "motorcycle").
      state_names: names of the n states, in order.
      input_names: names of the m inputs, in order.
      angle_states: indices of states that are angles (wrapped in errors).
      f: (x (n,), u (m,)) -> x_dot (n,).
      jacobians: (x (n,), u (m,)) -> (A (n x n), B (n x m)) = (df/dx, df/du).
      code, prm: the model as kernels take it (models/vehicles.py): its code (UNICYCLE,
        MOTORCYCLE, CAR) and parameter vector (N_PRM,); f and jacobians are those kernels
        with prm bound, run as written.
    """

    name: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    angle_states: tuple[int, ...]
    f: Callable[[FloatArray, FloatArray], FloatArray] = field(compare=False)
    jacobians: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]] = field(
        compare=False
    )
    code: int = -1
    prm: FloatArray = field(default_factory=lambda: np.zeros(N_PRM), compare=False)

    @property
    def n(self) -> int:
        return len(self.state_names)

    @property
    def m(self) -> int:
        return len(self.input_names)

    def error(self, x: FloatArray, x_ref: FloatArray) -> FloatArray:
        """Tracking error x - x_ref with angle states wrapped to [-pi, pi). Works on (..., n)."""
        e = np.asarray(x, dtype=np.float64) - np.asarray(x_ref, dtype=np.float64)
        if self.angle_states:
            idx = list(self.angle_states)
            e[..., idx] = wrap_angle(e[..., idx])
        return e

    def index(self, name: str) -> int:
        return self.state_names.index(name)


class Reference(Protocol):
    """A reference trajectory: states, feedforward inputs and the flat output.

    `state(t)` is x_ref (n,) in the model's state order, `input(t)` is the u* of
    eqs. 7.5 / 7.82 (the input that moves the model along the reference), and
    `flat(t)` returns the planar position, velocity and acceleration (each (2,))
    of the path, used by the flatness-based controller (eq. 7.54).
    """

    @property
    def state_names(self) -> tuple[str, ...]: ...

    def state(self, t: float) -> FloatArray: ...

    def input(self, t: float) -> FloatArray: ...

    def flat(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]: ...
