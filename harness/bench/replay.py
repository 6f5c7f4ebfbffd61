"""The physics a run needs: its own recorded controls replayed open loop, gravity on.

`record_controls` replays a run's inputs through its plant (untimed) and keeps the
actuator controls MuJoCo saw at every physics step (a control callback reads `d.ctrl`);
`replay_seconds` then times a bare loop of `mj_step` on those controls from the run's
initial state. Same inputs give bit-identical states in MuJoCo, so the replay is the run's
physics (same contacts, tyres loaded), and it checks that: the final state must equal the
run's. This is the honest yardstick of a run's loop; gravity-off stepping (bare.py) is
contact-free physics, which no run performs.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from unimoto.models.base import FloatArray


@dataclass(frozen=True)
class Replay:
    """A run's physics, ready to replay.

    state0: (k,) full integration state after the plant's reset (mj_getState).
    controls: (N x nu) the actuator controls of the N physics steps.
    final_qpos: (nq,) the state the run reached (the replay must reach it).
    """

    state0: FloatArray
    controls: FloatArray
    final_qpos: FloatArray


_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


def mujoco_of(plant: object) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The MjModel and MjData of a MuJoCo plant (the motorcycle's or the unicycle's)."""
    for model, data in (("mjmodel", "mjdata"), ("mj_model", "mj_data")):
        if hasattr(plant, model):
            return getattr(plant, model), getattr(plant, data)
    raise TypeError(f"{type(plant).__name__} is not a MuJoCo plant")


def record_controls(
    plant: object, x0: FloatArray, u0: FloatArray, inputs: FloatArray, dt: float
) -> Replay:
    """Replay `inputs` (K x m), held dt [s] each, through a MuJoCo plant reset at (x0, u0)."""
    m, d = mujoco_of(plant)
    plant.reset(x0, u0)  # type: ignore[attr-defined]
    state0 = np.empty(mujoco.mj_stateSize(m, _SPEC))
    mujoco.mj_getState(m, d, state0, _SPEC)
    seen: list[FloatArray] = []
    mujoco.set_mjcb_control(lambda _m, dd: seen.append(np.array(dd.ctrl)))
    try:
        for u in inputs:
            plant.advance(u, dt)  # type: ignore[attr-defined]
    finally:
        mujoco.set_mjcb_control(None)
    return Replay(state0, np.array(seen), np.array(d.qpos))


def replay_seconds(model: mujoco.MjModel, replay: Replay, repeats: int = 3) -> tuple[float, bool]:
    """(wall time [s] of the bare replay, the fastest of `repeats`; whether every repeat
    reached the run's final state). The fastest, as timeit reports: the yardstick is the
    physics' own cost, and a shared machine only ever adds to it."""
    best, reached = float("inf"), True
    for _ in range(repeats):
        d = mujoco.MjData(model)
        mujoco.mj_setState(model, d, replay.state0, _SPEC)
        controls = replay.controls
        ctrl = d.ctrl
        t0 = time.perf_counter()
        for c in controls:
            ctrl[:] = c
            mujoco.mj_step(model, d)
        best = min(best, time.perf_counter() - t0)
        reached = reached and bool(np.array_equal(d.qpos, replay.final_qpos))
    return best, reached
