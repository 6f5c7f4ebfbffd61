"""Forces and torques on the bodies of a MuJoCo plant: pushes and gusts, physics step by step.

MuJoCo adds MjData.xfrc_applied[b] = (F, tau) (world frame, at body b's centre of mass) to
the generalized forces of every mj_step, and keeps it until it is changed (DESIGN.md 7): a
force switched on must be switched off by the code that switched it on. `apply_forces` is
that code, called by a plant's advance kernel before each of its mj_step: at physics step i
each listed body gets the sum of the wrenches whose window [start, stop) holds i, zero
otherwise, so a push of force F over T seconds (T / h whole steps of h) delivers the
impulse J = F T exactly in the integrator's sense:

    p(t + T) - p(t) = sum_i h (F + F_other,i)     (semi-implicit Euler, momentum p = m v)

`applied` records d(t): the mean wrench of each control period, sum_i (F_i, tau_i) / n over
its n physics steps, summed over the perturbations.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from unimoto.models.base import FloatArray
from unimoto.models.kernel import kernel


class Forces(NamedTuple):
    """The run's force perturbations as the plant's advance applies them.

    xfrc (nbody x 6): a view of MjData.xfrc_applied; body (k,): the body each wrench acts
    on; start, stop (k,): the physics steps [start, stop) it acts over; wrench (k x 6):
    (F [N], tau [N m]) in the world frame at the body's centre of mass; scale (k x L): the
    factor on wrench j at physics step start[j] + l (1 for a push or a step gust; a sine
    or a seeded random profile otherwise; L the longest window); step (1,): the
    physics steps taken since the run's start; per_period: physics steps a control period;
    applied (N x 6): the mean wrench of each control period (d(t) of the recording).
    """

    xfrc: FloatArray
    body: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    wrench: FloatArray
    scale: FloatArray
    step: np.ndarray
    per_period: int
    applied: FloatArray


def no_forces(xfrc: FloatArray) -> Forces:
    """A Forces record with no perturbation (the plant's own until a run installs one)."""
    i64 = np.zeros(0, dtype=np.int64)
    return Forces(xfrc, i64, i64, i64, np.zeros((0, 6)), np.zeros((0, 1)),
                  np.zeros(1, dtype=np.int64), 1, np.zeros((0, 6)))  # fmt: skip


@kernel
def apply_forces(fr: Forces) -> None:
    """Set xfrc_applied for the physics step about to be taken, then count it.

    Each listed body's row is zeroed, then every wrench active at step i (start <= i <
    stop) is added to it; bodies not listed are never touched (a run without perturbations
    leaves xfrc_applied as MuJoCo holds it: zero)."""
    n = len(fr.body)
    if n == 0:
        return
    i = fr.step[0]
    for j in range(n):
        for c in range(6):
            fr.xfrc[fr.body[j], c] = 0.0
    k = i // fr.per_period
    for j in range(n):
        if fr.start[j] <= i < fr.stop[j]:
            g = fr.scale[j, i - fr.start[j]]
            for c in range(6):
                w = fr.wrench[j, c] * g
                fr.xfrc[fr.body[j], c] += w
                if k < fr.applied.shape[0]:
                    fr.applied[k, c] += w / fr.per_period
    fr.step[0] = i + 1
