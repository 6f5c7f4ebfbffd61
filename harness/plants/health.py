"""What every MuJoCo plant checks after a step: a finite state and no instability warning.

MuJoCo meets a NaN, an Inf or a huge value in qpos, qvel, qacc or ctrl by resetting the data
or ignoring the control, and warns once; a plant that went on would report a state the
commands never produced. `instability` turns those warnings into the plant's failure reason
(its text says "not finite", which the run loop reports as `diverged`).

MuJoCo's own warning handler prints to stdout and appends to MUJOCO_LOG.TXT in the working
directory. Importing this module routes the text to the "mujoco" logger instead (shown on
stderr at WARNING level): the run's status and message carry the failure, and a headless run
leaves no stray file behind.
"""

from __future__ import annotations

import logging

import mujoco
import numpy as np

_log = logging.getLogger("mujoco")

_UNSTABLE = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)


def _warn(message: str) -> None:
    _log.warning("MuJoCo: %s", message)


mujoco.set_mju_user_warning(_warn)


def instability(d: mujoco.MjData) -> str | None:
    """Why the simulation in `d` cannot be trusted since its last reset, or None."""
    if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
        return "state is not finite"
    for w in _UNSTABLE:
        if d.warning[int(w)].number > 0:
            return f"simulation is not finite: MuJoCo {w.name}, a NaN, Inf or huge value"
    return None
