"""The control steps of built-in stages, many in one compiled call (or run as written).

`control_step` is the stages of harness/pipeline/stages.py in their order: sample, check,
and (before the last sample) estimate, control, advance, predict. It returns the first
code that is not GO (harness/pipeline/codes.py), with its figures, or GO; SAMPLED on the
last sample. `control_steps` runs a block of consecutive steps and stops at the first that
ends the run. The loop (harness/loop.py) calls it once per block when every stage is built
in, so the records cross from Python once a block, not once a step; numba compiles one
specialization per combination of record types (plant, filter, controller), so a run
compiles only what it uses.
"""

from __future__ import annotations

from unimoto.harness.pipeline import codes, stages
from unimoto.harness.pipeline.log import Log
from unimoto.harness.pipeline.stages import CONTROLLER_S, ESTIMATOR_S, PLANT_S, Run, Sensors
from unimoto.models.kernel import entry, kernel


@kernel
def sense(
    k: int, last: bool, p: object, s: Sensors, f: object, log: Log, run: Run
) -> tuple[int, float, float]:
    """The first half of step k: sample, check, and (before the last sample, where a filter
    is in the loop) estimate; SAMPLED on the last sample."""
    stages.sample(k, p, log, k * run.dt)
    code, f1, f2 = stages.check(k, p, log, run)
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


@kernel
def control_step(
    k: int,
    last: bool,
    p: object,
    s: Sensors,
    f: object,
    c: object,
    log: Log,
    run: Run,
) -> tuple[int, float, float]:
    """Step k (see the module's text); last: whether step k is the last sample."""
    code, f1, f2 = sense(k, last, p, s, f, log, run)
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


def control_steps(
    k0: int,
    k1: int,
    last: int,
    p: object,
    s: Sensors,
    f: object,
    c: object,
    log: Log,
    run: Run,
) -> tuple[int, int, float, float]:
    """Steps k0 .. k1 - 1 (`control_step`, step `last` the last sample): (k, code, f1, f2)
    of the first step k whose code is not GO, else (k1 - 1, GO, 0, 0)."""
    for k in range(k0, k1):
        code, f1, f2 = control_step(k, k == last, p, s, f, c, log, run)
        if code != codes.GO:
            return k, code, f1, f2
    return k1 - 1, codes.GO, 0.0, 0.0


STEP = entry(control_steps)
