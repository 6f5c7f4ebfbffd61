"""The one explicit factory: scenario -> model, plant, reference, sensors, estimator, controller.

No registries and no keyword pass-through: each `match` arm names what it builds
and with which fields of the scenario.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from unimoto.controllers.base import Controller, StepInfo
from unimoto.estimators.base import Estimator
from unimoto.harness import perturbations
from unimoto.harness.plants.base import Plant
from unimoto.harness.plants.cache import PlantCache
from unimoto.harness.plants.model import ModelPlant
from unimoto.harness.plants.road import RoadGeom
from unimoto.harness.scenario import (
    DkfConfig,
    EkfConfig,
    FlatnessControllerConfig,
    HinfControllerConfig,
    HinfKfConfig,
    LqrControllerConfig,
    NoControllerConfig,
    NoEstimatorConfig,
    PluginControllerConfig,
    PluginEstimatorConfig,
    Scenario,
    UkfConfig,
)
from unimoto.harness.sensors import Sensors
from unimoto.models.base import FloatArray, Model, Reference
from unimoto.models.belief import Belief
from unimoto.models.motorcycle import MotorcycleParams

# Default diagonal of Q per vehicle, in the model's state order.
DEFAULT_Q = {
    "unicycle": (10.0, 10.0, 10.0),
    "motorcycle": (10.0, 10.0, 10.0, 10.0, 1.0, 1.0, 1.0),
}


@dataclass
class Setup:
    """Everything one run needs, built from a scenario."""

    model: Model
    plant: Plant
    reference: Reference
    controller: Controller
    sensors: Sensors | None
    estimator: Estimator | None
    road: tuple[RoadGeom, ...] = ()
    """The MuJoCo plant's road, as placed on the reference path (perturbations.road)."""


class FeedforwardOnly:
    """controller.kind none: no feedback; the input is the reference's feedforward u*."""

    def __init__(self) -> None:
        self.info = StepInfo()

    def reset(self, u0: FloatArray) -> None:
        self.info = StepInfo()

    def __call__(self, t: float, belief: Belief, ref: Reference) -> FloatArray:
        return np.asarray(ref.input(t), dtype=np.float64)


def build_plant(
    scn: Scenario, plants: PlantCache | None = None, road: tuple[RoadGeom, ...] = ()
) -> Plant:
    """The true plant, with the road's geoms (MuJoCo only; perturbations.road). MuJoCo
    plants come from `plants` when given (built there on first use); keys hold only what
    changes the compiled model."""
    pc = scn.plant
    plants = plants if plants is not None else PlantCache()
    match (scn.vehicle, pc.kind):
        case ("unicycle", "model"):
            from unimoto.models.unicycle import unicycle_model

            return ModelPlant(unicycle_model(), timestep=pc.timestep)
        case ("motorcycle", "model"):
            from unimoto.models.motorcycle import motorcycle_model

            return ModelPlant(motorcycle_model(MotorcycleParams()), timestep=pc.timestep)
        case ("unicycle", "mujoco"):
            from unimoto.harness.plants.unicycle import MujocoUnicyclePlant

            return plants.get(
                ("unicycle", pc.timestep, pc.mass_scale, road),
                lambda: MujocoUnicyclePlant(
                    timestep=pc.timestep, mass_scale=pc.mass_scale, road=road
                ),
            )
        case ("motorcycle", "mujoco"):
            from unimoto.harness.plants.motorcycle import MujocoMotorcyclePlant

            pos = (pc.payload_pos[0], pc.payload_pos[1], pc.payload_pos[2])
            return plants.get(
                ("motorcycle", pc.timestep, pc.mass_scale, pc.trail, pc.head_angle,
                 pc.payload_kg, pos, road),
                lambda: MujocoMotorcyclePlant(
                    timestep=pc.timestep,
                    mass_scale=pc.mass_scale,
                    trail=pc.trail,
                    head_angle=pc.head_angle,
                    payload_kg=pc.payload_kg,
                    payload_pos=pos,
                    road=road,
                ),
            )  # fmt: skip
    raise AssertionError(f"unhandled plant {scn.vehicle}/{pc.kind}")


def build_reference(scn: Scenario, model: Model, params: MotorcycleParams | None) -> Reference:
    rc = scn.reference
    wps = [list(p) for p in rc.waypoints] if rc.waypoints is not None else None
    if scn.vehicle == "unicycle":
        from unimoto.harness.references.unicycle import unicycle_reference

        return unicycle_reference(rc.path, speed=rc.speed, size=rc.size, waypoints=wps)
    from unimoto.harness.references.motorcycle import motorcycle_reference

    return motorcycle_reference(
        rc.path, speed=rc.speed, params=params or MotorcycleParams(), size=rc.size, waypoints=wps
    )


def build_controller(scn: Scenario, model: Model, *, source: str = "") -> Controller:
    """The scenario's controller; a plugin is imported, called and checked here (a failure
    is a ScenarioError naming `source` and controller.factory)."""
    cc = scn.controller
    match cc:
        case HinfControllerConfig():
            from unimoto.controllers.hinf import HinfController

            return HinfController(
                model=model,
                r=cc.r,
                rho=cc.rho,
                q=_q(scn, cc.q),
                feedforward=cc.feedforward,
                on_infeasible=cc.on_infeasible,
                rho_margin=cc.rho_margin,
                solver=cc.solver,
                feedforward_lead=0.5 / cc.rate_hz,
            )
        case LqrControllerConfig():
            from unimoto.controllers.hinf import LqrController

            return LqrController(
                model=model,
                r=cc.r,
                q=_q(scn, cc.q),
                feedforward=cc.feedforward,
                on_infeasible="error" if cc.on_infeasible == "error" else "hold",
                solver=cc.solver,
                feedforward_lead=0.5 / cc.rate_hz,
            )
        case FlatnessControllerConfig():
            from unimoto.controllers.flatness import FlatnessController

            return FlatnessController(poles=cc.poles, dt=1.0 / cc.rate_hz, xi_min=cc.xi_min)
        case NoControllerConfig():
            return FeedforwardOnly()
        case PluginControllerConfig():
            from unimoto.harness.plugins import ControllerContext, build_controller_plugin

            ctx = ControllerContext(
                model=model, dt=1.0 / cc.rate_hz, params=cc.params, vehicle=scn.vehicle
            )
            return build_controller_plugin(cc.factory, ctx, source=source or scn.name or "run")
    raise AssertionError(f"unhandled controller {cc.kind}")


def _q(scn: Scenario, q: list[float] | None) -> tuple[float, ...]:
    return tuple(q) if q is not None else DEFAULT_Q[scn.vehicle]


def build_estimator(
    scn: Scenario, model: Model, sensors: Sensors, *, source: str = ""
) -> Estimator | None:
    """The scenario's estimator (None for kind none); a plugin as in build_controller."""
    ec = scn.estimator
    meas_std = sensors.noise_std_by_state(model.n)
    # None: each filter's own default (a per-second variance for the model-state
    # filters; an acceleration intensity for the derivative-free filter).
    from unimoto.estimators.dkf import DEFAULT_ACCEL_INTENSITY
    from unimoto.estimators.ekf import DEFAULT_PROCESS_VAR

    if isinstance(ec, EkfConfig | HinfKfConfig | UkfConfig):
        if isinstance(ec.process_var, list) and len(ec.process_var) != model.n:
            raise ValueError(f"estimator.process_var needs {model.n} entries, one per state")
    match ec:
        case NoEstimatorConfig():
            return None
        case EkfConfig():
            from unimoto.estimators.ekf import EKF

            pv = DEFAULT_PROCESS_VAR if ec.process_var is None else ec.process_var
            return EKF(model=model, meas_std=meas_std, process_var=pv)
        case DkfConfig():
            from unimoto.estimators.dkf import DerivativeFreeKF

            accel = DEFAULT_ACCEL_INTENSITY if ec.process_var is None else ec.process_var
            return DerivativeFreeKF(
                model=model,
                meas_std=meas_std,
                measure=tuple(ch for ch in ec.measure if ch in model.state_names),
                process_var=accel,
            )
        case HinfKfConfig():
            from unimoto.estimators.hinf_kf import HInfinityKF

            pv = DEFAULT_PROCESS_VAR if ec.process_var is None else ec.process_var
            return HInfinityKF(model=model, meas_std=meas_std, process_var=pv, theta=ec.theta)
        case UkfConfig():
            from unimoto.estimators.ukf import UKF

            pv = DEFAULT_PROCESS_VAR if ec.process_var is None else ec.process_var
            return UKF(model=model, meas_std=meas_std, process_var=pv)
        case PluginEstimatorConfig():
            from unimoto.harness.plugins import (
                EstimatorContext,
                SensorSpec,
                build_estimator_plugin,
                read_only,
            )

            rate = scn.controller.rate_hz
            spec = SensorSpec(
                measure=tuple(ec.measure),
                noise_std=tuple(float(s) for s in ec.noise_std),
                rate_hz=tuple(float(r) for r in (ec.rate_hz or [rate] * len(ec.measure))),
                state_idx=tuple(int(i) for i in sensors.state.idx),
                state_noise_std=read_only(meas_std),
                input_idx=tuple(int(i) for i in sensors.inputs.idx),
            )
            ctx = EstimatorContext(
                model=model,
                dt=1.0 / rate,
                sensors=spec,
                params=ec.params,
                vehicle=scn.vehicle,
                initial_std=ec.initial_std,
            )
            return build_estimator_plugin(ec.factory, ctx, source=source or scn.name or "run")
    raise AssertionError(f"unhandled estimator {ec.kind}")


def build(scn: Scenario, plants: PlantCache | None = None, *, source: str = "") -> Setup:
    """Everything one run of `scn` needs; MuJoCo plants come from `plants` when given.

    source: the scenario's file, named by the one-line errors of a plugin that fails to
    import, to build or to conform (ScenarioError)."""
    plant = build_plant(scn, plants)
    params = getattr(plant, "params", None) if scn.vehicle == "motorcycle" else None
    if params is not None and scn.controller.model_terms:
        from unimoto.harness.plants.motorcycle import MujocoMotorcyclePlant

        assert isinstance(plant, MujocoMotorcyclePlant)  # the schema allows no other
        terms = set(scn.controller.model_terms)
        params = dataclasses.replace(
            params,
            kappa=(plant.gyro_kappa if "gyroscopic" in terms else 0.0)
            + (plant.crown_kappa if "crown" in terms else 0.0),
            lean_steer="lean_steer" in terms,
        )
    if scn.vehicle == "unicycle":
        from unimoto.models.unicycle import unicycle_model

        model = unicycle_model()
    else:
        from unimoto.models.motorcycle import motorcycle_model

        model = motorcycle_model(params or MotorcycleParams())
    if plants is None:
        reference = build_reference(scn, model, params)
    else:  # the owner's runs share the references of identical settings
        rc = scn.reference
        wps = None if rc.waypoints is None else tuple(tuple(p) for p in rc.waypoints)
        key = (scn.vehicle, rc.path, rc.speed, rc.size, wps, params)
        reference = plants.references.get(key, lambda: build_reference(scn, model, params))
    road = perturbations.road(scn, reference, where=source)
    if road:  # the plant again, now with the road placed on the reference's path
        plant = build_plant(scn, plants, road)
    controller = build_controller(scn, model, source=source)
    sensors = None
    estimator = None
    ec = scn.estimator
    if not isinstance(ec, NoEstimatorConfig):
        sensors = Sensors.build(model, ec.measure, ec.noise_std, ec.rate_hz, scn.controller.rate_hz)
        estimator = build_estimator(scn, model, sensors, source=source)
    return Setup(model, plant, reference, controller, sensors, estimator, road)
