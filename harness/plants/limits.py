"""Actuator limits: which of a MuJoCo model's actuators sit at their force or control range.

A MuJoCo actuator with `forcelimited` clips its force to `forcerange`, one with
`ctrllimited` clips its control to `ctrlrange`. An actuator is at its limit when its
force (`actuator_force`, of the last physics step) or its control is within a relative
`SATURATION_RTOL` of the range's end. The plants build one `ActuatorLimits` for the
actuators behind their paper inputs and ask it once per control period
(harness/plants/unicycle.py, harness/plants/motorcycle/plant.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

SATURATION_RTOL = 1e-6


@dataclass(frozen=True)
class ActuatorLimits:
    """The ranges of the actuators `act` (k,), the tolerance already applied: an actuator
    is at its limit when a limited force or control is <= lo or >= hi. Unlimited ones
    have lo = -inf, hi = inf."""

    act: np.ndarray
    force_lo: np.ndarray
    force_hi: np.ndarray
    ctrl_lo: np.ndarray
    ctrl_hi: np.ndarray

    @staticmethod
    def of(m: mujoco.MjModel, act: np.ndarray) -> ActuatorLimits:
        act = np.asarray(act, dtype=np.intp)

        def bounds(flag: np.ndarray, rng: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            on = np.asarray(flag)[act].astype(bool)
            lo, hi = np.asarray(rng, dtype=np.float64)[act].T
            tol = SATURATION_RTOL * np.maximum(np.abs(lo), np.abs(hi))
            return np.where(on, lo + tol, -np.inf), np.where(on, hi - tol, np.inf)

        f_lo, f_hi = bounds(m.actuator_forcelimited, m.actuator_forcerange)
        c_lo, c_hi = bounds(m.actuator_ctrllimited, m.actuator_ctrlrange)
        return ActuatorLimits(act, f_lo, f_hi, c_lo, c_hi)

    def saturated(self, d: mujoco.MjData) -> np.ndarray:
        """(k,) bool: each actuator at its force or control limit now."""
        force = d.actuator_force[self.act]
        ctrl = d.ctrl[self.act]
        return np.asarray(
            (force <= self.force_lo)
            | (force >= self.force_hi)
            | (ctrl <= self.ctrl_lo)
            | (ctrl >= self.ctrl_hi)
        )


def saturated(m: mujoco.MjModel, d: mujoco.MjData, act: np.ndarray) -> np.ndarray:
    """(len(act),) bool: each actuator of `act` at its force or control limit now."""
    return ActuatorLimits.of(m, act).saturated(d)
