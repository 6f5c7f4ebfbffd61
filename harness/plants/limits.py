"""Actuator limits: which of a MuJoCo model's actuators sit at their force or control range.

A MuJoCo actuator with `forcelimited` clips its force to `forcerange`, one with
`ctrllimited` clips its control to `ctrlrange`. An actuator is at its limit when its
force (`actuator_force`, of the last physics step) or its control is within a relative
`SATURATION_RTOL` of the range's end. The plants map their actuators onto the paper
inputs (harness/plants/unicycle.py, harness/plants/motorcycle/plant.py).
"""

from __future__ import annotations

import mujoco
import numpy as np

SATURATION_RTOL = 1e-6


def saturated(m: mujoco.MjModel, d: mujoco.MjData, act: np.ndarray) -> np.ndarray:
    """(len(act),) bool: each actuator of `act` at its force or control limit now."""
    act = np.asarray(act, dtype=np.intp)
    out = np.zeros(len(act), dtype=bool)
    force = np.asarray(d.actuator_force)[act]
    ctrl = np.asarray(d.ctrl)[act]
    for flag, rng, value in (
        (m.actuator_forcelimited, m.actuator_forcerange, force),
        (m.actuator_ctrllimited, m.actuator_ctrlrange, ctrl),
    ):
        lim = np.asarray(flag)[act].astype(bool)
        lo, hi = np.asarray(rng)[act, 0], np.asarray(rng)[act, 1]
        tol = SATURATION_RTOL * np.maximum(np.abs(lo), np.abs(hi))
        out |= lim & ((value <= lo + tol) | (value >= hi - tol))
    return out
