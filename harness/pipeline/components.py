"""The built-in controllers and filters as the pipeline's stages call them.

Each built-in component keeps its parameters and state in a record (a NamedTuple); the
stages call its kernels through these generic functions (models/kernel.py `generic`), by the
record's type:

  filter_update(f, z (k,), idx (k,) int64) -> status     the measurement update (0: ok)
  filter_predict(f, u (m,), dt) -> status                 the time update
  filter_belief(f) -> (x (n,), P (n x n))                 the belief on the paper's state
  filter_velocity(f, out (2,)) -> bool                    a velocity of the belief, if any
  control(c, k, x (n,), vel (2,), have_vel, log) -> (code, figure, figure2)
      the input u into log.u[k] and the step's diagnostics into log's rows

`records(setup)` makes the records of a built setup (None for a plugin).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from unimoto.controllers import flatness, hinf
from unimoto.estimators import dkf, ekf, hinf_kf, ukf
from unimoto.harness.pipeline import codes
from unimoto.harness.pipeline.log import Log
from unimoto.models.base import FloatArray
from unimoto.models.kernel import generic

filter_update = generic("filter_update", 3)
filter_predict = generic("filter_predict", 3)
filter_belief = generic("filter_belief", 1)
filter_velocity = generic("filter_velocity", 2)
control = generic("control", 6)


# ------------------------------------------------------------------ filters


class NoFilter(NamedTuple):
    """No estimator: the controller acts on the true state."""

    x: FloatArray
    P: FloatArray


class BeliefRecord(NamedTuple):
    """A plugin estimator's belief as the control stage reads a filter's: x, P, its
    velocity (2,) and whether it has one (1,)."""

    x: FloatArray
    P: FloatArray
    vel: FloatArray
    have_vel: np.ndarray


@filter_update.register(NoFilter)
def _none_update(f: NoFilter, z: FloatArray, idx: np.ndarray) -> int:
    return 0


@filter_predict.register(NoFilter)
def _none_predict(f: NoFilter, u: FloatArray, dt: float) -> int:
    return 0


@filter_belief.register(NoFilter)
def _none_belief(f: NoFilter) -> tuple[FloatArray, FloatArray]:
    return f.x, f.P


@filter_velocity.register(NoFilter)
def _none_velocity(f: NoFilter, out: FloatArray) -> bool:
    return False


@filter_belief.register(BeliefRecord)
def _plugin_belief(f: BeliefRecord) -> tuple[FloatArray, FloatArray]:
    return f.x, f.P


@filter_velocity.register(BeliefRecord)
def _plugin_velocity(f: BeliefRecord, out: FloatArray) -> bool:
    if f.have_vel[0]:
        out[0], out[1] = f.vel[0], f.vel[1]
    return bool(f.have_vel[0])


def _paper_state_filter(record: type, module: object) -> None:
    """Register a filter on the paper's state (its record holds x, P; no velocity) whose
    module has the kernels update(rec, z, idx) -> status and predict(rec, u, dt) -> status."""
    filter_update.register(record)(module.update)  # type: ignore[attr-defined]
    filter_predict.register(record)(module.predict)  # type: ignore[attr-defined]

    def belief(f: object) -> tuple[FloatArray, FloatArray]:
        return f.x, f.P  # type: ignore[attr-defined]

    def velocity(f: object, out: FloatArray) -> bool:
        return False

    filter_belief.register(record)(belief)
    filter_velocity.register(record)(velocity)


_paper_state_filter(ekf.EkfRecord, ekf)
_paper_state_filter(hinf_kf.HinfKfRecord, hinf_kf)
_paper_state_filter(ukf.UkfRecord, ukf)

# The derivative-free KF filters the flat outputs: its belief on the paper's state is
# `dkf.pose`, and it carries the velocity (z2, z4) once started.
filter_update.register(dkf.DkfRecord)(dkf.update)
filter_predict.register(dkf.DkfRecord)(dkf.predict)


@filter_belief.register(dkf.DkfRecord)
def _dkf_belief(f: dkf.DkfRecord) -> tuple[FloatArray, FloatArray]:
    return dkf.pose(f)


@filter_velocity.register(dkf.DkfRecord)
def _dkf_velocity(f: dkf.DkfRecord, out: FloatArray) -> bool:
    if f.started[0]:
        out[0], out[1] = f.z[1], f.z[3]
    return bool(f.started[0])


# ------------------------------------------------------------------ controllers


class FeedforwardRecord(NamedTuple):
    """controller.kind none: no feedback; the input is the reference's feedforward u*."""

    unused: int


@control.register(FeedforwardRecord)
def _feedforward_control(
    c: FeedforwardRecord, k: int, x: FloatArray, vel: FloatArray, have_vel: bool, log: Log
) -> tuple[int, float, float]:
    log.u[k] = log.u_ref[k]
    return codes.GO, 0.0, 0.0


@control.register(hinf.HinfRecord)
def _hinf_control(
    c: hinf.HinfRecord, k: int, x: FloatArray, vel: FloatArray, have_vel: bool, log: Log
) -> tuple[int, float, float]:
    """The H-infinity / LQR step (controllers/hinf.py) at the belief x, with its rows."""
    out = hinf.step(c, x, log.x_ref[k], log.u_ff[k])
    if out.status != hinf.DONE:
        return codes.CONTROLLER, float(out.status), float(out.check)
    log.rho_used[k] = out.rho_used
    log.feasible[k] = out.feasible
    if log.P_ctrl.shape[0]:
        log.P_ctrl[k] = out.P
        log.A_lin[k] = out.A
        log.B_lin[k] = out.B
    log.u[k] = out.u
    return codes.GO, 0.0, 0.0


@control.register(flatness.FlatnessRecord)
def _flatness_control(
    c: flatness.FlatnessRecord, k: int, x: FloatArray, vel: FloatArray, have_vel: bool, log: Log
) -> tuple[int, float, float]:
    """The flatness step (controllers/flatness.py) on the flat reference's row k."""
    fl = log.flat[k]
    u, singular = flatness.step(c, x, vel, have_vel, fl[0:2].copy(), fl[2:4].copy(), fl[4:6].copy())
    log.singular[k] = singular
    log.u[k] = u
    return codes.GO, 0.0, 0.0
