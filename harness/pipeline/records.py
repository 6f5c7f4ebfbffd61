"""The records of a built setup, as the pipeline's stages take them.

A built-in controller or filter becomes its record (harness/pipeline/components.py); a
plugin has none (None), and the loop calls it between the stage kernels. The sensors
become one record with the run's noise drawn beforehand from the scenario's generators,
in the order the stages use it (a generator's draws do not depend on how they are
grouped, so drawing a run's rows at once gives the numbers of drawing them step by step).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from unimoto.controllers.flatness import FlatnessController
from unimoto.controllers.hinf import HinfController, LqrController
from unimoto.estimators.dkf import DerivativeFreeKF
from unimoto.estimators.ekf import EKF
from unimoto.estimators.hinf_kf import HInfinityKF
from unimoto.estimators.ukf import UKF
from unimoto.harness.build import FeedforwardOnly, Setup
from unimoto.harness.output.arrays import RunArrays
from unimoto.harness.pipeline import components as comp
from unimoto.harness.pipeline.stages import Sensors
from unimoto.harness.references.table import TabulatedReference
from unimoto.harness.sensors import Sensors as SensorSet
from unimoto.models.base import FloatArray, Model
from unimoto.models.belief import Belief
from unimoto.models.errors import RiccatiInfeasible


def is_riccati(ctrl: object, n: int) -> bool:
    """Whether the controller solves a Riccati equation (it has a Q of the model's size)."""
    Q = getattr(ctrl, "Q", None)
    return isinstance(Q, np.ndarray) and Q.shape == (n, n)


def feedforward_lead(ctrl: object) -> float:
    """The lead [s] of a built-in H-infinity controller's feedforward (0 for others)."""
    if type(ctrl) in (HinfController, LqrController) and ctrl.feedforward:  # type: ignore[attr-defined]
        return float(ctrl.feedforward_lead)  # type: ignore[attr-defined]
    return 0.0


def flat_rows(ctrl: object, ref: TabulatedReference, t: FloatArray) -> FloatArray:
    """(N x 6) the flat output's position, velocity, acceleration at t, for a built-in
    flatness controller; (0 x 6) for others."""
    if type(ctrl) is not FlatnessController:
        return np.zeros((0, 6))
    out = np.empty((len(t), 6))
    for i, ti in enumerate(t):
        p, v, a = ref.flat(float(ti))
        out[i, 0:2], out[i, 2:4], out[i, 4:6] = p, v, a
    return out


def sensors_record(
    sensors: SensorSet | None,
    n_steps: int,
    rng: np.random.Generator,
    rng_odo: np.random.Generator,
    n: int,
) -> Sensors:
    """The sensors' record, with their noise of every control step (one row a step), and
    no faults (harness/perturbations.py `sensor_faults` adds them); n: the state size."""
    i64 = np.int64
    if sensors is None:
        z = np.zeros(0, dtype=i64)
        return Sensors(z, np.zeros(0), z, np.zeros(0, dtype=bool), np.zeros((n_steps, 0)),
                       z, np.zeros(0), z, np.zeros((n_steps, 0)), z, np.zeros((1, n)),
                       np.zeros((n_steps, 0), dtype=np.bool_), np.zeros((n_steps, 0)))  # fmt: skip
    st, ins = sensors.state, sensors.inputs
    noise = rng.standard_normal((n_steps, len(st.idx)))
    in_noise = (
        rng_odo.standard_normal((n_steps, len(ins.idx))) if len(ins.idx) else np.zeros((n_steps, 0))
    )
    return Sensors(
        idx=st.idx.astype(i64),
        std=np.asarray(st.std, dtype=np.float64),
        every=st.every.astype(i64),
        angle=np.asarray(st.angle, dtype=np.bool_),
        noise=noise,
        in_idx=ins.idx.astype(i64),
        in_std=np.asarray(ins.std, dtype=np.float64),
        in_every=ins.every.astype(i64),
        in_noise=in_noise,
        lag=np.zeros(len(st.idx), dtype=i64),
        buf=np.zeros((1, n)),
        drop=np.zeros((n_steps, len(st.idx)), dtype=np.bool_),
        extra=np.zeros((n_steps, len(st.idx))),
    )


# The built-in filters: their objects hold the records their kernels update.
_FILTERS: tuple[type, ...] = (EKF, HInfinityKF, DerivativeFreeKF, UKF)


def filter_record(est: object) -> Any:
    """The record of a built-in estimator (its own, updated in place by the stages);
    NoFilter without an estimator; None for a plugin."""
    if est is None:
        return comp.NoFilter(np.zeros(0), np.zeros((0, 0)))
    if type(est) in _FILTERS:
        return est.record  # type: ignore[attr-defined]
    return None


def controller_record(ctrl: object, model: Model) -> Any:
    """The record of a built-in controller after its reset (its own, updated in place by
    the stages); None for a plugin, or a built-in whose step is not a kernel (the scipy
    solver, a model without kernels)."""
    kind = type(ctrl)
    if kind in (HinfController, LqrController):
        c: Any = ctrl
        return c.record if c.solver != "scipy" and model.code >= 0 else None
    if kind is FlatnessController:
        return ctrl.record  # type: ignore[attr-defined]
    if kind is FeedforwardOnly:
        return comp.FeedforwardRecord(0)
    return None


def belief_record(belief: Belief, vel: FloatArray) -> Any:
    """A plugin estimator's belief as the control stage reads a filter's."""
    have = belief.velocity is not None
    v = np.asarray(belief.velocity if have else vel, dtype=np.float64).copy()
    return comp.BeliefRecord(
        np.array(belief.x, dtype=np.float64), np.array(belief.P, dtype=np.float64), v,
        np.array([have]),
    )  # fmt: skip


def is_built_in(part: object) -> bool:
    """Whether a plant, controller or estimator is one of the package's own (a plugin is
    not: its backend is its own business)."""
    return type(part).__module__.startswith("unimoto.") and not type(part).__module__.startswith(
        "unimoto.harness.plugins"
    )


def all_built_in(setup: Setup) -> bool:
    """Whether every stage of the setup is built in (the step is one kernel call)."""
    model = setup.model
    if not hasattr(setup.plant, "record") or model.code < 0:
        return False
    f = filter_record(setup.estimator)
    return f is not None and controller_record(setup.controller, model) is not None


def controller_error(ctrl: object, t: float, belief: Belief, ref: Any) -> Exception:
    """The exception of a built-in controller's refused step: the controller's own, from
    its own call on the same state (a refusal changes none of it)."""
    try:
        ctrl(t, belief, ref)  # type: ignore[operator]
    except RiccatiInfeasible as exc:
        return exc
    return RuntimeError("the controller's kernel refused a step its own call decides")


def filter_error(est: object, code: float, idx: np.ndarray) -> Exception:
    """The exception a built-in filter's refused step (its status code) stands for."""
    return est.error(int(code), idx)  # type: ignore[attr-defined, no-any-return]


def singular_events(ctrl: object, arrays: RunArrays) -> int | None:
    """The flatness controller's guarded singular steps (None for other controllers)."""
    counter = getattr(ctrl, "singular_events", None)
    if type(ctrl) is FlatnessController:
        return int(np.count_nonzero(arrays.singular))
    return int(counter()) if callable(counter) else None
