"""What every MuJoCo plant checks after a step: a finite state and no instability warning.

MuJoCo meets a NaN, an Inf or a huge value in qpos, qvel, qacc or ctrl by resetting the data
or ignoring the control, and warns once; a plant that went on would report a state the
commands never produced. `instability` turns those warnings into the plant's failure, with
status `diverged`.

MuJoCo's own warning handler prints to stdout and appends to MUJOCO_LOG.TXT in the working
directory. A plant calls `route_warnings` when it is built: from then on the text goes to the
"mujoco" logger (shown on stderr at WARNING level), the run's status and message carry the
failure, and a headless run leaves no stray file behind. Importing this module changes nothing.
"""

from __future__ import annotations

import logging

import mujoco
import numpy as np

from unimoto.harness.plants.base import PlantFailure

_log = logging.getLogger("mujoco")

_UNSTABLE = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)
_UNSTABLE_AT = tuple((w, int(w)) for w in _UNSTABLE)
# Their indices in MjData.warning (the compiled motorcycle step reads the counts there).
UNSTABLE_INDICES = tuple(i for _, i in _UNSTABLE_AT)


def _warn(message: str) -> None:
    _log.warning("MuJoCo: %s", message)


def route_warnings() -> None:
    """Send MuJoCo's warnings to the "mujoco" logger instead of stdout and MUJOCO_LOG.TXT."""
    mujoco.set_mju_user_warning(_warn)


def instability(d: mujoco.MjData) -> PlantFailure | None:
    """Why the simulation in `d` cannot be trusted since its last reset, or None."""
    if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
        return PlantFailure("diverged", "state is not finite")
    counts = d.warning.number  # every warning's count, in one read
    for w, i in _UNSTABLE_AT:
        if counts[i] > 0:
            why = f"simulation is not finite: MuJoCo {w.name}, a NaN, Inf or huge value"
            return PlantFailure("diverged", why)
    return None
