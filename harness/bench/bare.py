"""Bare MuJoCo stepping: the speed of the physics alone, the benchmark's yardstick."""

from __future__ import annotations

import copy
import time

import mujoco


def bare_step_seconds(model: mujoco.MjModel, data: mujoco.MjData, sim_seconds: float) -> float:
    """Wall time [s] of a plain mj_step loop over `sim_seconds`, from the state in `data`.

    The vehicle starts as the caller placed it (upright and rolling, after a plant
    reset) with its actuator set-points held. Gravity is switched off in a copy of
    the model, so the open-loop vehicle keeps rolling upright on its tyres, with the
    same contacts as the controlled run, instead of falling over and touching the
    ground with more geoms (which would make the yardstick slower, the ratio kinder).
    """
    m = copy.copy(model)
    m.opt.gravity[:] = 0.0
    d = copy.copy(data)
    steps = int(round(sim_seconds / m.opt.timestep))
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return time.perf_counter() - t0
