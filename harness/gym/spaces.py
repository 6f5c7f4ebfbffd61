"""The spaces of an environment: the action's bounds and the observation's layouts.

Action: the paper model's inputs in its input order and units (unicycle: v [m/s],
omega [rad/s]; motorcycle: v_dot [m/s^2], delta_dot [rad/s]), float64. The bounds come
from the actuators behind the inputs: a plant with `input_bounds()` (the MuJoCo unicycle:
each input alone at the wheel servos' `ctrlrange`) gives them; the MuJoCo motorcycle's
servos are force-limited only and the paper's model has no actuators, so their inputs are
unbounded (+-inf).

Observation (float64), by mode:

    measured  (2k,) the k measured channels of `estimator.measure`, in that order and in
              the model's units, each held at its latest delivered reading (0.0 before
              the first: every channel delivers at t = 0 unless a latency or a dropout
              of `disturbance.perturbations` delays it), then k flags: 1.0 where the
              channel delivered at this step, 0.0 where it was held (a slower sensor, a
              late or dropped sample, the last sample)
    estimate  (n,) the estimator's belief after this step's measurement (state order)
    state     (3n,) the true state x, the reference x_ref and the tracking error
              x - x_ref (angles wrapped), in the model's state order
"""

from __future__ import annotations

from typing import Literal

import gymnasium
import numpy as np

from unimoto.models.base import FloatArray

ObservationMode = Literal["measured", "estimate", "state"]
OBSERVATION_MODES: tuple[ObservationMode, ...] = ("measured", "estimate", "state")


def action_bounds(plant: object, m: int) -> tuple[FloatArray, FloatArray]:
    """(lo, hi) of the plant's paper inputs (module text)."""
    bounds = getattr(plant, "input_bounds", None)
    if bounds is None:
        return np.full(m, -np.inf), np.full(m, np.inf)
    lo, hi = bounds()
    return np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)


def action_space(plant: object, m: int) -> gymnasium.spaces.Box:
    lo, hi = action_bounds(plant, m)
    return gymnasium.spaces.Box(lo, hi, shape=(m,), dtype=np.float64)


def observation_space(mode: ObservationMode, n: int, k: int) -> gymnasium.spaces.Box:
    """The Box of an observation mode, n states, k measured channels."""
    if mode == "measured":
        lo = np.concatenate([np.full(k, -np.inf), np.zeros(k)])
        hi = np.concatenate([np.full(k, np.inf), np.ones(k)])
        return gymnasium.spaces.Box(lo, hi, shape=(2 * k,), dtype=np.float64)
    size = n if mode == "estimate" else 3 * n
    return gymnasium.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
