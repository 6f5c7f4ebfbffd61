"""The two pipeline calls of an environment's step, as kernels (models/kernel.py).

`step(action)` is `given_input` (the second half of step k with the action as u[k]) and
then `observed` (the first half of step k + 1, with what the observation and the reward
need), each one compiled call (or run as written on the interpreted backend). They are
harness/pipeline/step.py's `actuate` and `sense` with the few lines an environment adds.
"""

from __future__ import annotations

from unimoto.harness.pipeline import codes, stages
from unimoto.harness.pipeline.components import filter_velocity
from unimoto.harness.pipeline.log import Log
from unimoto.harness.pipeline.stages import Run, Sensors
from unimoto.harness.pipeline.step import actuate, sense
from unimoto.models import vehicles
from unimoto.models.base import FloatArray
from unimoto.models.kernel import entry, kernel


@kernel
def eq715_cost(e: FloatArray, q: FloatArray, r: float, du: FloatArray) -> float:
    """e'Qe + r du'du with Q = diag(q): the integrand of eq. 7.15 without its disturbance
    term (reward.py)."""
    c = 0.0
    for j in range(len(e)):
        c += q[j] * e[j] * e[j]
    for j in range(len(du)):
        c += r * du[j] * du[j]
    return c


def given_input(
    k: int, p: object, s: Sensors, f: object, log: Log, run: Run
) -> tuple[int, float, float]:
    """The second half of step k with u[k] given from outside, recorded as a plugin
    controller's: the velocity the estimate and u imply where the filter carries none (as
    `stages.control`), then `actuate`."""
    if log.x_hat.shape[0]:
        vel = log.vel_hat[k].copy()
        if not filter_velocity(f, vel):
            xd = vehicles.f(run.code, run.prm, log.x_hat[k].copy(), log.u[k].copy())
            log.vel_hat[k, 0] = xd[0]
            log.vel_hat[k, 1] = xd[1]
    return actuate(k, p, s, f, log, run)


@kernel
def observation(
    k: int,
    delivered: bool,
    s: Sensors,
    log: Log,
    run: Run,
    z: FloatArray,
    fresh: FloatArray,
    xs: FloatArray,
    q: FloatArray,
    r: float,
) -> float:
    """What an environment observes of sample k: where `delivered` (a measurement step,
    not the last sample), the channels delivered at k in z (the others held) with
    fresh[c] 1.0 where channel c delivered; xs (3n,) = x, x_ref and the tracking error
    e = x - x_ref at k (angles wrapped). Returns the eq. 7.15 cost of the step that led
    there (`eq715_cost` of e and u[k-1] - u_ref[k-1]; 0 at k = 0)."""
    fresh[:] = 0.0
    if delivered and len(s.idx):
        stages.channels(k, s, log.x[k], z, fresh)
    angles = vehicles.angle_flags(run.code)
    n = log.x.shape[1]
    for j in range(n):
        d = log.x[k, j] - log.x_ref[k, j]
        xs[j] = log.x[k, j]
        xs[n + j] = log.x_ref[k, j]
        xs[2 * n + j] = vehicles.wrap(d) if angles[j] else d
    if k == 0:
        return 0.0
    return eq715_cost(xs[2 * n :], q, r, log.u[k - 1] - log.u_ref[k - 1])


def observed(
    k: int,
    last: bool,
    p: object,
    s: Sensors,
    f: object,
    log: Log,
    run: Run,
    z: FloatArray,
    fresh: FloatArray,
    xs: FloatArray,
    q: FloatArray,
    r: float,
) -> tuple[int, float, float, float]:
    """`sense` of step k, then its `observation` (the cost last)."""
    code, f1, f2 = sense(k, last, p, s, f, log, run)
    cost = observation(k, code == codes.GO, s, log, run, z, fresh, xs, q, r)
    return code, f1, f2, cost


GIVEN = entry(given_input)
OBSERVED = entry(observed)
OBSERVATION = entry(observation)
