"""One control step of built-in stages, as one compiled call (or run as written).

`control_step` is the stages of harness/pipeline/stages.py in their order: sample, check,
and (before the last sample) estimate, control, advance, predict. It returns the first
code that is not GO (harness/pipeline/codes.py), with its figures, or GO; SAMPLED on the
last sample. The loop (harness/loop.py) calls it once per step when every stage is built
in; numba compiles one specialization per combination of record types (plant, filter,
controller), so a run compiles only what it uses.
"""

from __future__ import annotations

import numpy as np

from unimoto.harness.pipeline import codes, stages
from unimoto.harness.pipeline.log import Log
from unimoto.harness.pipeline.stages import CONTROLLER_S, ESTIMATOR_S, PLANT_S, Run, Sensors
from unimoto.models.kernel import entry, kernel


@kernel
def sense(
    k: int, last: bool, geoms: np.ndarray, p: object, s: Sensors, f: object, log: Log, run: Run
) -> tuple[int, float, float]:
    """The first half of step k: sample, check, and (before the last sample, where a filter
    is in the loop) estimate; SAMPLED on the last sample."""
    stages.sample(k, p, log, k * run.dt)
    code, f1, f2 = stages.check(k, p, log, geoms, run)
    if code != codes.GO:
        return code, f1, f2
    if last:
        return codes.SAMPLED, 0.0, 0.0
    if log.x_hat.shape[0]:
        c0 = stages.now(run)
        code, f1, f2 = stages.estimate(k, f, s, log, run)
        run.spent[ESTIMATOR_S] += stages.now(run) - c0
    return code, f1, f2


@kernel
def actuate(
    k: int, p: object, s: Sensors, f: object, log: Log, run: Run
) -> tuple[int, float, float]:
    """The second half of step k after its input u[k]: advance the plant one period, then
    the filter's prediction."""
    c2 = stages.now(run)
    stages.advance(k, p, log, run)
    c3 = stages.now(run)
    run.spent[PLANT_S] += c3 - c2
    if log.x_hat.shape[0]:
        code, f1 = stages.predict(k, p, f, s, log, run)
        run.spent[ESTIMATOR_S] += stages.now(run) - c3
        if code != codes.GO:
            return code, f1, 0.0
    return codes.GO, 0.0, 0.0


def control_step(
    k: int,
    last: bool,
    geoms: np.ndarray,
    p: object,
    s: Sensors,
    f: object,
    c: object,
    log: Log,
    run: Run,
) -> tuple[int, float, float]:
    """Step k (see the module's text); geoms: the plant's contact pairs of the last physics
    step (harness/plants/base.py `failure`)."""
    code, f1, f2 = sense(k, last, geoms, p, s, f, log, run)
    if code != codes.GO:
        return code, f1, f2
    c1 = stages.now(run)
    code, f1, f2 = stages.control(k, c, f, log, run)
    c2 = stages.now(run)
    if code != codes.GO:
        return code, f1, f2
    if log.P_ctrl.shape[0]:
        log.solve_us[k] = (c2 - c1) * 1e6
    run.spent[CONTROLLER_S] += c2 - c1
    return actuate(k, p, s, f, log, run)


STEP = entry(control_step)
