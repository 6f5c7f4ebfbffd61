"""The plant contract: what the loop asks of the true vehicle, and how a plant says it failed.

A plant is the "real" vehicle. Controllers and estimators never see it; the loop reads its
paper-model state and hands it inputs. The plants: `model.py` (the paper's model by RK4),
`unicycle.py` and `motorcycle.py` (MuJoCo).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np

from unimoto.harness.output.arrays import GeomVisual
from unimoto.models.base import FloatArray, Model
from unimoto.models.kernel import generic

# |roll| beyond which the motorcycle has fallen [rad].
ROLL_LIMIT_RAD = 1.0


@dataclass(frozen=True)
class PlantFailure:
    """Why a plant cannot go on: `fell` (the vehicle is down, or touched the ground with a part
    that is not a tyre) or `diverged` (the simulation itself is not finite)."""

    status: Literal["fell", "diverged"]
    reason: str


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

    def failure(self) -> PlantFailure | None:
        """None while the run may go on, else what ended it (a status and a reason)."""

    def body_poses(self) -> tuple[FloatArray, FloatArray] | None:
        """World positions (nbody x 3) and wxyz quaternions (nbody x 4), or None."""

    def at_limit(self) -> np.ndarray | None:
        """(m,) bool: each paper input whose actuators were at a force, control or rate
        limit at the end of the last advance; None for a plant without limits."""


# The plant step's kernels, by the type of the plant's record (models/kernel.py `generic`):
# each plant registers its own with `plant_kernels`, the loop's stages call these.
#   state(p, x (n,), vel (2,)): the paper state and the planar velocity, written in place
#   failure(p) -> (code, figure): harness/plants/failures.py (the contacts of the last
#     physics step read from the record, harness/plants/contacts.py)
#   advance(p, u (m,), duration [s]): hold u for the control period
#   poses(p, pos (nb x 3), quat (nb x 4)): the bodies' world poses
#   measured_input(p, out (m,)): the input as the vehicle's own sensors see it
#   at_limit(p, out (m,) bool) -> bool: each input's actuators at a limit at the end of the
#     last advance (False: a plant without limits)
state = generic("plant_state", 3)
failure = generic("plant_failure", 1)
advance = generic("plant_advance", 3)
poses = generic("plant_poses", 3)
measured_input = generic("plant_measured_input", 2)
at_limit = generic("plant_at_limit", 2)


def plant_kernels(record: type, **kernels: Callable[..., Any]) -> None:
    """Register a plant's kernels (state, failure, advance, poses, measured_input,
    at_limit) for its record type."""
    table = {
        "state": state,
        "failure": failure,
        "advance": advance,
        "poses": poses,
        "measured_input": measured_input,
        "at_limit": at_limit,
    }
    if set(kernels) != set(table):
        raise ValueError(f"a plant registers exactly {sorted(table)}, got {sorted(kernels)}")
    for name, fn in kernels.items():
        table[name].register(record)(fn)
