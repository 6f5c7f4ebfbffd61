"""The scenario: one typed tree (pydantic v2) describing a run, loaded from YAML.

Every key is documented here; an unknown key, a wrong type or an out-of-range
value is a `ScenarioError` whose one-line message names the file and the field.
`--set dotted.key=value` overrides are parsed as YAML and applied to the raw
tree before validation, so they are validated exactly like the file.

The YAML is read strictly (`parse_yaml`): one document that is a mapping, UTF-8, no
duplicate key at any level, nesting at most MAX_DEPTH deep. Every number must be
finite. Time is exact: the control period is a whole number of physics steps and the
duration a whole number of control periods, so the plant simulates exactly `duration`.
The name is a safe file stem: the outputs are NAME.rrd / .npz / .json inside --out.
"""

from __future__ import annotations

import math
import re
import unicodedata
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from unimoto.harness.references.paths import PATHS
from unimoto.models import motorcycle, unicycle
from unimoto.models.errors import ScenarioError

STATE_NAMES = {"unicycle": unicycle.STATE_NAMES, "motorcycle": motorcycle.STATE_NAMES}
INPUT_NAMES = {"unicycle": unicycle.INPUT_NAMES, "motorcycle": motorcycle.INPUT_NAMES}


# Nesting depth of a scenario document (the schema needs 4: waypoints in reference).
MAX_DEPTH = 16
# Nodes of a document after its aliases are expanded.
MAX_NODES = 100_000
# Characters of a run name: NAME.json and its temporary name fit a 255-byte file name.
MAX_NAME = 200
# Physics steps per control step: a signal is handled between control steps, so this
# bounds how long a run takes to stop (1000 steps: 0.05 to 0.15 s for the motorcycle
# model's RK4, the slowest plant, on an idle or a busy machine; about 0.01 s for MuJoCo).
MAX_PHYSICS_STEPS_PER_CONTROL = 1000
# Relative slack of the whole-number checks of time (float rounding of 0.01 / 0.001).
_EXACT = 1e-9
# Size of a path [m]: below 1 cm a path's curvature at the slowest speed asks for turn
# rates no vehicle has; above 10 km the splines' tables (sampled per metre) overflow.
SIZE_MIN, SIZE_MAX = 0.01, 1e4
# Waypoints [m] and the start's offset (initial_error, in each state's unit) and the
# motorcycle's payload position [m]: beyond these a number is a typo, not a scenario.
WAYPOINT_REACH = 1e5
INITIAL_ERROR_MAX = 1e3
PAYLOAD_REACH = 2.0
# Standard deviation of the input noise, in each input's unit.
INPUT_NOISE_MAX = 1e3


def _not_bool(v: Any) -> Any:
    # YAML reads yes/no/true/false as booleans; pydantic would take them as 1.0 / 0.0.
    if isinstance(v, bool):
        raise ValueError("Input should be a number, not a boolean")
    return v


def _finite(v: Any) -> Any:
    """A number (or numeric text) that is NaN, infinite or beyond float range is refused."""
    v = _not_bool(v)
    if isinstance(v, int | float | str):
        try:
            f = float(v)
        except (ValueError, OverflowError):
            if isinstance(v, str):
                return v  # not a number at all: pydantic says so
            raise ValueError("must be finite") from None
        if not math.isfinite(f):
            raise ValueError("must be finite")
    return v


# Every float of the scenario: finite, never a boolean.
Num = Annotated[float, BeforeValidator(_finite)]
Int = Annotated[int, BeforeValidator(_not_bool)]


def check_stem(name: str) -> str:
    """`name` if it is a safe file stem, else ValueError saying why.

    Refused: empty, longer than MAX_NAME characters (or UTF-8 bytes), a path separator
    (/ or \\), a leading '.' (hidden files, '.' and '..'), control or format characters.
    """
    if not name:
        raise ValueError("empty (a run name is the outputs' file stem)")
    if len(name) > MAX_NAME or len(name.encode("utf-8", "surrogatepass")) > MAX_NAME:
        raise ValueError(f"longer than {MAX_NAME} characters (a run name is a file stem)")
    for ch in ("/", "\\"):
        if ch in name:
            raise ValueError(f"{name!r} holds a path separator {ch!r} (a run name is a file stem)")
    if name.startswith("."):
        raise ValueError(f"{name!r} starts with '.' (a run name is a file stem)")
    bad = [c for c in name if unicodedata.category(c) in ("Cc", "Cf", "Cs")]
    if bad:
        raise ValueError(f"{name!r} holds a control character {bad[0]!r}")
    return name


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PlantConfig(_Strict):
    kind: Literal["mujoco", "model"] = "mujoco"
    """mujoco: the MJCF vehicle; model: the paper's model integrated by RK4."""
    timestep: Num = Field(0.001, gt=0.0, le=0.01)
    """Physics step [s]."""
    mass_scale: Num = Field(1.0, gt=0.0, le=10.0)
    """True mass / nominal mass (Table 7.4: 1.3 = +30 %). The controller keeps the nominal model."""
    trail: Num = Field(0.0, ge=-0.3, le=0.3)
    """Motorcycle only: mechanical trail of the front fork [m]."""
    head_angle: Num = Field(0.0, ge=0.0, le=0.6)
    """Motorcycle only: steering axis tilt from vertical [rad]."""
    payload_kg: Num = Field(0.0, ge=0.0, le=200.0)
    """Motorcycle only: a load [kg] welded to the frame at payload_pos, unknown to the
    controller (it moves the centre of mass up and back; mass_scale does not)."""
    payload_pos: tuple[Num, Num, Num] = (0.35, 0.0, 0.6)
    """Motorcycle only: the load's centre [m] in the frame: x forward from the rear axle,
    y left, z up from the axle (the default: above the seat, 0.9 m above the ground);
    each coordinate within PAYLOAD_REACH of the axle."""

    @field_validator("payload_pos")
    @classmethod
    def _reach(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(abs(c) > PAYLOAD_REACH for c in v):
            raise ValueError(f"each coordinate must lie within {PAYLOAD_REACH:g} m of the axle")
        return v


class ReferenceConfig(_Strict):
    path: str = "circle"
    """unicycle: circle | eight | curve | parking | waypoints;
    motorcycle: lane_change | circle | slalom | overtake | waypoints."""
    speed: Num = Field(1.0, gt=0.0, le=40.0)
    """Nominal speed along the path [m/s]."""
    size: Num | None = Field(None, ge=SIZE_MIN, le=SIZE_MAX)
    """Characteristic size [m] (circle radius, eight half-width, ...), SIZE_MIN..SIZE_MAX;
    None: the path's default."""
    waypoints: list[tuple[Num, Num]] | None = None
    """With path: waypoints, the [x, y] points [m] smoothed into a C2 curve; each
    coordinate within WAYPOINT_REACH of the origin."""

    @model_validator(mode="after")
    def _waypoints_given(self) -> ReferenceConfig:
        if self.path == "waypoints" and (self.waypoints is None or len(self.waypoints) < 2):
            raise ValueError("path 'waypoints' needs reference.waypoints with at least 2 points")
        for i, p in enumerate(self.waypoints or []):
            if abs(p[0]) > WAYPOINT_REACH or abs(p[1]) > WAYPOINT_REACH:
                raise ValueError(
                    f"reference.waypoints.{i}: each coordinate must lie within "
                    f"{WAYPOINT_REACH:g} m of the origin"
                )
        return self


# "package.module:attribute[.attribute]": Python identifiers joined by dots, one colon.
_DOTTED = r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*"
PLUGIN_FACTORY = re.compile(rf"{_DOTTED}:{_DOTTED}")


def _factory_syntax(v: str) -> str:
    if not PLUGIN_FACTORY.fullmatch(v):
        raise ValueError(f"{v!r} is not of the form 'package.module:attribute'")
    return v


PluginFactory = Annotated[str, AfterValidator(_factory_syntax)]


class _ControllerBase(_Strict):
    """What every controller kind has: its rate, and the model it is designed on."""

    rate_hz: Num = Field(100.0, gt=0.0, le=10000.0)
    """Control rate [Hz]: the input is held for 1 / rate_hz seconds."""
    model_terms: list[Literal["gyroscopic", "crown", "lean_steer"]] = Field(default_factory=list)
    """Motorcycle on the MuJoCo plant only: terms added to the seed's point-mass model for
    the controller, the filter and the reference. gyroscopic: the wheels' spin torque
    (kappa = I_s / (m h r_w), read from the MJCF); crown: the leaned tyre's contact shift
    (kappa += a / (h - a), a = w^2 / r the tyre's crown radius, read from the MJCF);
    lean_steer: curvature tan(delta) / (p cos(phi)). Empty (the default): the seed's
    corrected model."""


# Bounds of the Riccati weights: beyond them 1/r, 1/rho^2 or q alone spans more than 12
# orders of magnitude of the equation's terms (Q ~ 1..10, B'B ~ 1), where no solver
# returns a P worth checking and 1/rho^2 may underflow to 0 or overflow (rho = 1e-300).
R_MIN, R_MAX = 1e-6, 1e6
RHO_MIN, RHO_MAX = 1e-3, 1e6
Q_MIN, Q_MAX = 1e-6, 1e6
# Flatness poles [1/s]: slower than -1e-3 is no feedback within an hour; faster than -1e3 is
# ten times any control rate the schema allows per pole pair at 100 Hz (the discrete loop
# is unstable long before).
POLE_MIN, POLE_MAX = -1e3, -1e-3


class _RiccatiWeights(_ControllerBase):
    r: Num = Field(0.1, ge=R_MIN, le=R_MAX)
    """Input weight r of eq. 7.15 (bounds R_MIN..R_MAX)."""
    q: list[Num] | None = None
    """Diagonal of Q in the model's state order (each in Q_MIN..Q_MAX); None: the
    vehicle's default."""
    feedforward: bool = True
    """False: the literal law u = -(1/r) B'P e of eq. 7.27 (no reference feedforward)."""
    solver: Literal["fast", "scipy"] = "fast"

    @model_validator(mode="after")
    def _check_q(self) -> _RiccatiWeights:
        if self.q is not None and any(not (Q_MIN <= v <= Q_MAX) for v in self.q):
            raise ValueError(f"controller.q entries must lie in [{Q_MIN:g}, {Q_MAX:g}]")
        return self


class HinfControllerConfig(_RiccatiWeights):
    """kind hinf: the nonlinear H-infinity controller of Sect. 7.2.4."""

    kind: Literal["hinf"] = "hinf"
    rho: Num = Field(10.0, ge=RHO_MIN, le=RHO_MAX)
    """Attenuation level rho of eq. 7.15 (bounds RHO_MIN..RHO_MAX)."""
    on_infeasible: Literal["error", "hold", "raise_rho"] = "raise_rho"
    rho_margin: Num = Field(1.5, ge=1.0, le=100.0)
    """raise_rho uses the smallest feasible rho times this margin."""


class LqrControllerConfig(_RiccatiWeights):
    """kind lqr: the same design with rho -> infinity."""

    kind: Literal["lqr"] = "lqr"
    on_infeasible: Literal["error", "hold", "raise_rho"] = "raise_rho"
    """error: end the run; hold or raise_rho (there is no rho to raise): keep the last P."""


class FlatnessControllerConfig(_ControllerBase):
    """kind flatness: the flatness-based controller of Sect. 7.3.2 (unicycle)."""

    kind: Literal["flatness"] = "flatness"
    poles: tuple[Num, Num] = (-2.0, -3.0)
    """Closed-loop poles of each double integrator (eq. 7.55) [1/s], in POLE_MIN..POLE_MAX."""
    xi_min: Num = Field(0.1, gt=0.0, le=40.0)
    """Smallest |xi| [m/s] before the singularity guard clamps it."""

    @model_validator(mode="after")
    def _check_poles(self) -> FlatnessControllerConfig:
        if any(not (POLE_MIN <= p <= POLE_MAX) for p in self.poles):
            raise ValueError(
                f"controller.poles must be negative, in [{POLE_MIN:g}, {POLE_MAX:g}] 1/s"
            )
        return self


class NoControllerConfig(_ControllerBase):
    """kind none: no feedback, the inputs held at the reference's feedforward."""

    kind: Literal["none"] = "none"


class PluginControllerConfig(_ControllerBase):
    """kind plugin: the object that `factory` returns (unimoto.harness.plugins)."""

    kind: Literal["plugin"] = "plugin"
    factory: PluginFactory
    """"package.module:attribute", a callable importable where the run runs, called with a
    ControllerContext (unimoto.harness.plugins, docs/plugins.md)."""
    params: dict[str, Any] = Field(default_factory=dict)
    """Free-form parameters handed to the factory (ctx.params)."""


# Bounds of the estimator's numbers, in the unit of each state or channel (m, rad, m/s,
# rad/s): a standard deviation beyond STD_MAX (1 km, 1000 rad) says nothing a filter can
# use, and its square overflows nothing; below STD_MIN the covariance underflows to zero.
STD_MIN, STD_MAX = 1e-6, 1e3
NOISE_MIN = 1e-9
PROCESS_VAR_MIN, PROCESS_VAR_MAX = 1e-12, 1e6


class _EstimatorBase(_Strict):
    """What every estimator kind but none has: the sensors and the initial uncertainty."""

    measure: list[str] = Field(default_factory=lambda: ["x", "y"])
    """Measured channels, by the model's state names; on the unicycle also its inputs:
    v (wheel odometry) and omega (yaw-rate gyro), used in the estimator's prediction."""
    noise_std: list[Num] = Field(default_factory=lambda: [0.02, 0.02])
    """Standard deviation of each measured channel, in the channel's unit
    (NOISE_MIN..STD_MAX)."""
    rate_hz: list[Num] | None = None
    """Sample rate of each channel [Hz]: controller.rate_hz divided by a whole number, at
    least 1 / duration (one sample per run); None: every control step."""
    initial_std: Num = Field(0.5, ge=STD_MIN, le=STD_MAX)
    """Initial standard deviation of every state of the estimate (STD_MIN..STD_MAX)."""

    @model_validator(mode="after")
    def _check_sensors(self) -> _EstimatorBase:
        if len(self.noise_std) != len(self.measure):
            raise ValueError(
                f"estimator.noise_std has {len(self.noise_std)} entries "
                f"for {len(self.measure)} measured channels"
            )
        if any(not (NOISE_MIN <= s <= STD_MAX) for s in self.noise_std):
            raise ValueError(
                f"estimator.noise_std entries must be positive, in [{NOISE_MIN:g}, {STD_MAX:g}]"
            )
        if self.rate_hz is not None:
            if len(self.rate_hz) != len(self.measure):
                raise ValueError("estimator.rate_hz needs one rate per measured channel")
            if any(not (r > 0.0) for r in self.rate_hz):
                raise ValueError("estimator.rate_hz entries must be positive")
        if len(set(self.measure)) != len(self.measure):
            raise ValueError("estimator.measure lists a channel twice")
        return self


ProcessVar = Num | list[Num] | None


def _check_process_var(pv: ProcessVar) -> None:
    values = pv if isinstance(pv, list) else [] if pv is None else [pv]
    if any(not (PROCESS_VAR_MIN <= v <= PROCESS_VAR_MAX) for v in values):
        raise ValueError(
            f"estimator.process_var must be positive, in [{PROCESS_VAR_MIN:g}, {PROCESS_VAR_MAX:g}]"
        )


class _FilterBase(_EstimatorBase):
    process_var: ProcessVar = None
    """Process noise: variance per second of each state (one number, or one per state)
    for ekf, hinf and ukf (0.1, their default, is the seed's 1e-3 per step at 100 Hz);
    white-acceleration intensity [m^2/s^3] per axis for dkf (default 0.05).
    None: the filter's default. Bounds PROCESS_VAR_MIN..PROCESS_VAR_MAX."""

    @model_validator(mode="after")
    def _check_pv(self) -> _FilterBase:
        _check_process_var(self.process_var)
        return self


class NoEstimatorConfig(_Strict):
    """kind none: the controller sees the true state (no sensors, no filter)."""

    kind: Literal["none"] = "none"

    @property
    def initial_std(self) -> float:
        """No estimate, so no initial uncertainty: the default of the other kinds, for code
        that reads it of any kind (not a key: kind none accepts none)."""
        return float(_EstimatorBase.model_fields["initial_std"].default)


class EkfConfig(_FilterBase):
    """kind ekf: the extended Kalman filter."""

    kind: Literal["ekf"] = "ekf"


class DkfConfig(_FilterBase):
    """kind dkf: the derivative-free Kalman filter on the flat outputs (unicycle)."""

    kind: Literal["dkf"] = "dkf"


class HinfKfConfig(_FilterBase):
    """kind hinf: the H-infinity Kalman filter of eqs. 7.115-7.116."""

    kind: Literal["hinf"] = "hinf"
    theta: Num = Field(0.0, ge=0.0)
    """The theta of eq. 7.115 (0: the Kalman filter)."""


class UkfConfig(_FilterBase):
    """kind ukf: the unscented Kalman filter."""

    kind: Literal["ukf"] = "ukf"


class PluginEstimatorConfig(_EstimatorBase):
    """kind plugin: the object that `factory` returns (unimoto.harness.plugins)."""

    kind: Literal["plugin"] = "plugin"
    factory: PluginFactory
    """"package.module:attribute", called with an EstimatorContext (docs/plugins.md)."""
    params: dict[str, Any] = Field(default_factory=dict)
    """Free-form parameters handed to the factory (ctx.params)."""


def _default_kind(default: str) -> Callable[[Any], Any]:
    """A section given as a mapping without `kind` takes the default kind."""

    def fill(v: Any) -> Any:
        if isinstance(v, dict) and "kind" not in v:
            return {**v, "kind": default}
        return v

    return fill


# One model per kind, told apart by `kind` (pydantic's discriminated union): a key of
# another kind (controller.poles with kind hinf) is an unknown key.
ControllerConfig = Annotated[
    HinfControllerConfig
    | LqrControllerConfig
    | FlatnessControllerConfig
    | NoControllerConfig
    | PluginControllerConfig,
    Field(discriminator="kind"),
    BeforeValidator(_default_kind("hinf")),
]
EstimatorConfig = Annotated[
    NoEstimatorConfig | EkfConfig | DkfConfig | HinfKfConfig | UkfConfig | PluginEstimatorConfig,
    Field(discriminator="kind"),
    BeforeValidator(_default_kind("none")),
]
# The model of each kind, per section (the order is the one error messages list).
KINDS: dict[str, dict[str, type[_Strict]]] = {
    "controller": {
        "hinf": HinfControllerConfig,
        "lqr": LqrControllerConfig,
        "flatness": FlatnessControllerConfig,
        "none": NoControllerConfig,
        "plugin": PluginControllerConfig,
    },
    "estimator": {
        "none": NoEstimatorConfig,
        "ekf": EkfConfig,
        "dkf": DkfConfig,
        "hinf": HinfKfConfig,
        "ukf": UkfConfig,
        "plugin": PluginEstimatorConfig,
    },
}


def kind_keys(section: str, kind: str) -> frozenset[str]:
    """The keys that `section` (controller | estimator) of kind `kind` accepts."""
    return frozenset(KINDS[section][kind].model_fields)


# The bodies a force may act on, by vehicle (the MJCF's, tests/test_perturbations.py).
BODIES = {
    "unicycle": ("chassis", "wheel_left", "wheel_right"),
    "motorcycle": ("rear_frame", "rear_wheel", "fork", "front_wheel"),
}
# Size of a force [N] or torque [N m], an impulse [N s] or angular impulse [N m s]: beyond
# it a number is a typo.
FORCE_MAX = 1e5
Vec3 = tuple[Num, Num, Num]


def _bounded_vec(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if any(abs(c) > FORCE_MAX for c in v):
        raise ValueError(f"entries must lie within {FORCE_MAX:g}")
    return v


Wrench3 = Annotated[Vec3, AfterValidator(_bounded_vec)]


class _BodyForce(_Strict):
    body: str
    """The body it acts on (unicycle: chassis, wheel_left, wheel_right; motorcycle:
    rear_frame (the frame with the rider's seat), rear_wheel, fork, front_wheel), at its
    centre of mass, in the world frame."""
    start: Num = Field(0.0, ge=0.0)
    """When it starts [s]: a whole number of physics steps."""


class PushConfig(_BodyForce):
    """An impulse: the constant force impulse / duration over [start, start + duration)."""

    kind: Literal["push"]
    impulse: Wrench3 = (0.0, 0.0, 0.0)
    """Linear impulse J [N s], world frame: the body's momentum changes by J (plus what
    gravity, the contacts and the actuators add meanwhile)."""
    angular_impulse: Wrench3 = (0.0, 0.0, 0.0)
    """Angular impulse [N m s], world frame, about the body's centre of mass."""
    duration: Num = Field(0.05, gt=0.0, le=10.0)
    """[s]: a whole number of physics steps."""


class GustConfig(_BodyForce):
    """Wind over [start, start + duration) (to the end: no duration): (force, torque)
    times a profile g(t): shape step, g = 1; sine, g = sin(2 pi frequency (t - start));
    random, band-limited seeded noise, g a first-order low-pass of white noise with
    cutoff `frequency`, unit variance from its first step (its own stream), so that
    (force, torque) is the wind's standard deviation."""

    kind: Literal["gust"]
    force: Wrench3 = (0.0, 0.0, 0.0)
    """[N], world frame."""
    torque: Wrench3 = (0.0, 0.0, 0.0)
    """[N m], world frame."""
    duration: Num | None = Field(None, gt=0.0)
    """[s]: a whole number of physics steps; None: to the end of the run."""
    shape: Literal["step", "sine", "random"] = "step"
    frequency: Num = Field(1.0, gt=0.0, le=100.0)
    """[Hz]: the sine's frequency, or the random wind's cutoff (sine and random only)."""


class _SensorFault(_Strict):
    channels: list[str] | None = None
    """The measured states it acts on (estimator.measure's state channels); None: all."""


class SensorLatencyConfig(_SensorFault):
    """Each listed channel delivers at t_k what it measured at t_k - delay."""

    kind: Literal["sensor_latency"]
    delay: Num = Field(gt=0.0, le=10.0)
    """[s]: a whole number of control periods."""


class DropoutConfig(_SensorFault):
    """Measurements lost: all of the listed channels within each window, and each sample
    with a probability (its own seeded stream)."""

    kind: Literal["dropout"]
    windows: list[tuple[Num, Num]] = Field(default_factory=list)
    """(start [s], duration [s]) pairs, each a whole number of control periods."""
    probability: Num = Field(0.0, ge=0.0, le=1.0)
    """Of losing each sample of each listed channel."""


class OutliersConfig(_SensorFault):
    """Gross errors: each sample of each listed channel is, with probability rate, off by
    +-size (the sign drawn at random; its own seeded stream)."""

    kind: Literal["outliers"]
    rate: Num = Field(gt=0.0, le=1.0)
    size: Num = Field(gt=0.0, le=1e4)
    """In the channel's unit (m, rad, rad/s, m/s)."""


class SensorBiasConfig(_SensorFault):
    """A constant offset on each listed channel over [start, start + duration)."""

    kind: Literal["sensor_bias"]
    offset: Num = Field(ge=-1e4, le=1e4)
    """In the channel's unit (m, rad, rad/s, m/s)."""
    start: Num = Field(0.0, ge=0.0)
    """When it starts [s]: a whole number of control periods."""
    duration: Num | None = Field(None, gt=0.0)
    """[s]: a whole number of control periods; None: to the end of the run."""


class _RoadFeature(_Strict):
    at: Num = Field(ge=0.0, le=1e5)
    """Where it is [m]: arc length along the reference path from its start (harness/road.py);
    it must lie on the path the run covers."""
    length: Num = Field(gt=0.0, le=100.0)
    """[m] along the path."""
    width: Num = Field(3.0, gt=0.0, le=100.0)
    """[m] across the path."""


class BumpConfig(_RoadFeature):
    """A bump across the road, its crest at `at`: a cylinder lying across the path that
    stands `height` above the ground over `length`."""

    kind: Literal["bump"]
    height: Num = Field(gt=0.0, le=0.5)
    """[m]."""
    length: Num = Field(1.0, gt=0.0, le=100.0)


class RoughnessConfig(_RoadFeature):
    """Seeded random roughness over `length` from `at` on: bumps of chord `wavelength`
    side by side along the path, bump j of height amplitude (0.05 + 0.95 u_j), u_j
    uniform on [0, 1) from its own stream (harness/plants/road.py)."""

    kind: Literal["roughness"]
    amplitude: Num = Field(gt=0.0, le=0.2)
    """The largest bump's height [m]."""
    wavelength: Num = Field(gt=0.0, le=10.0)
    """[m]: each bump's chord along the path (the stretch holds length // wavelength)."""
    length: Num = Field(5.0, gt=0.0, le=100.0)

    @model_validator(mode="after")
    def _count(self) -> RoughnessConfig:
        n = math.floor(self.length / self.wavelength + 1e-9)
        if not 1 <= n <= 1000:
            raise ValueError(f"length / wavelength gives {n} bumps; the stretch takes 1 to 1000")
        return self


class IceConfig(_RoadFeature):
    """A patch of low-friction ground from `at` to `at` + length along the path, 1 mm thick
    (harness/road.py), with sliding friction mu (the ground's: 1)."""

    kind: Literal["ice"]
    mu: Num = Field(gt=0.0, le=1.0)


class _ActuatorFault(_Strict):
    channels: list[str] | None = None
    """The inputs it acts on, by the model's input names (unicycle v, omega; motorcycle
    v_dot, delta_dot); None: all."""


class ActuatorLatencyConfig(_ActuatorFault):
    """Each listed input reaches the plant delay seconds after it was commanded (before
    t = delay, the reference's input at t = 0, which the plant starts with)."""

    kind: Literal["actuator_latency"]
    delay: Num = Field(gt=0.0, le=10.0)
    """[s]: a whole number of control periods."""


class _ActuatorWindow(_ActuatorFault):
    start: Num = Field(0.0, ge=0.0)
    """When it starts [s]: a whole number of control periods."""
    duration: Num | None = Field(None, gt=0.0)
    """[s]: a whole number of control periods; None: to the end of the run."""


class ActuatorStuckConfig(_ActuatorWindow):
    """Over [start, start + duration) each listed input holds what the actuator applied
    in the period before start."""

    kind: Literal["actuator_stuck"]


class ActuatorWeakConfig(_ActuatorWindow):
    """Over [start, start + duration) each listed input is applied times gain."""

    kind: Literal["actuator_weak"]
    gain: Num = Field(ge=0.0, le=10.0)
    """The factor on the commanded input (0: the actuator is dead, 1: no fault)."""


Perturbation = Annotated[
    PushConfig
    | GustConfig
    | SensorLatencyConfig
    | DropoutConfig
    | OutliersConfig
    | SensorBiasConfig
    | BumpConfig
    | RoughnessConfig
    | IceConfig
    | ActuatorLatencyConfig
    | ActuatorStuckConfig
    | ActuatorWeakConfig,
    Field(discriminator="kind"),
]
ACTUATOR_KINDS = ("actuator_latency", "actuator_stuck", "actuator_weak")
SENSOR_KINDS = ("sensor_latency", "dropout", "outliers", "sensor_bias")
ROAD_KINDS = ("bump", "roughness", "ice")
PERTURBATION_KINDS = ("push", "gust", *SENSOR_KINDS, *ROAD_KINDS, *ACTUATOR_KINDS)
# The kinds a plant takes: the model plant has no bodies to push and no road.
PLANT_KINDS = {
    "mujoco": PERTURBATION_KINDS,
    "model": (*SENSOR_KINDS, *ACTUATOR_KINDS),
}


class DisturbanceConfig(_Strict):
    """External disturbances of the true plant (the seed's Table 7.2)."""

    input_noise_std: list[Num] | None = None
    """Per-input standard deviation of white noise added to the applied input (seeded),
    in each input's unit, in [0, INPUT_NOISE_MAX]."""
    perturbations: list[Perturbation] = Field(default_factory=list, max_length=64)
    """Pushes, gusts and sensor faults (harness/perturbations.py), each with its timing;
    the random ones each draw from their own stream (the i-th from child 3 + i of the
    seed's SeedSequence), so adding one changes no other stream's draws."""

    @field_validator("input_noise_std")
    @classmethod
    def _bounded(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and any(not (0.0 <= s <= INPUT_NOISE_MAX) for s in v):
            raise ValueError(f"entries must lie in [0, {INPUT_NOISE_MAX:g}]")
        return v


class Scenario(_Strict):
    name: str | None = None
    """Run name: the outputs' file stem (at most MAX_NAME characters, no path separator,
    no leading '.', no control characters); None: the file's stem."""
    vehicle: Literal["unicycle", "motorcycle"] = "unicycle"
    duration: Num = Field(40.0, gt=0.0, le=3600.0)
    """Simulated seconds."""
    seed: Int = Field(0, ge=0)
    """The only source of randomness."""
    plant: PlantConfig = PlantConfig()
    reference: ReferenceConfig = ReferenceConfig()
    initial_error: dict[str, Num] = Field(default_factory=dict)
    """Offset of the true start from the reference, by state name, in the state's unit
    (at most INITIAL_ERROR_MAX in size)."""
    controller: ControllerConfig = HinfControllerConfig()
    estimator: EstimatorConfig = NoEstimatorConfig()
    disturbance: DisturbanceConfig = DisturbanceConfig()

    @field_validator("name")
    @classmethod
    def _stem(cls, v: str | None) -> str | None:
        return None if v is None else check_stem(v)

    @model_validator(mode="after")
    def _exact_time(self) -> Scenario:
        check_time(self.duration, self.controller.rate_hz, self.plant.timestep)
        return self

    @model_validator(mode="after")
    def _cross_check(self) -> Scenario:
        names = STATE_NAMES[self.vehicle]
        paths = PATHS[self.vehicle]
        if self.reference.path not in paths:
            raise ValueError(
                f"reference.path {self.reference.path!r} is not a {self.vehicle} path "
                f"(one of {', '.join(paths)})"
            )
        for key, off in self.initial_error.items():
            if key not in names:
                raise ValueError(f"initial_error.{key} is not a {self.vehicle} state ({names})")
            if abs(off) > INITIAL_ERROR_MAX:
                raise ValueError(f"initial_error.{key} must lie within {INITIAL_ERROR_MAX:g}")
        inputs = INPUT_NAMES[self.vehicle] if self.vehicle == "unicycle" else ()
        est = self.estimator
        if isinstance(est, _EstimatorBase):
            for ch in est.measure:
                if ch not in names and ch not in inputs:
                    raise ValueError(
                        f"estimator.measure: {ch!r} is not a {self.vehicle} state or "
                        f"measurable input ({', '.join(names + inputs)})"
                    )
            if est.rate_hz is not None:
                check_sensor_rates(est.rate_hz, self.controller.rate_hz, self.duration)
        q = getattr(self.controller, "q", None)
        if q is not None and len(q) != len(names):
            raise ValueError(
                f"controller.q has {len(q)} entries, the {self.vehicle} has {len(names)} states"
            )
        n_in = 2
        noise = self.disturbance.input_noise_std
        if noise is not None and len(noise) != n_in:
            raise ValueError(f"disturbance.input_noise_std needs {n_in} entries")
        if self.controller.kind == "flatness" and self.vehicle != "unicycle":
            raise ValueError("controller.kind flatness is defined for the unicycle only")
        if self.controller.kind == "flatness" and self.reference.path == "parking":
            raise ValueError(
                "controller.kind flatness cannot drive path 'parking': the manoeuvre stops, "
                "where the flat compensator is singular (xi = 0); use hinf or lqr"
            )
        if self.controller.model_terms and (
            self.vehicle != "motorcycle" or self.plant.kind != "mujoco"
        ):
            raise ValueError(
                "controller.model_terms extends the motorcycle model for the MuJoCo plant "
                "(its kappa comes from the MJCF); use vehicle motorcycle, plant.kind mujoco"
            )
        pc, default = self.plant, PlantConfig()
        if pc.kind == "model" and pc.mass_scale != 1.0:
            raise ValueError(
                "plant.mass_scale changes the MuJoCo vehicle; the model plant has no mass "
                "(use plant.kind mujoco)"
            )
        for key in ("trail", "head_angle", "payload_kg", "payload_pos"):
            changed = getattr(pc, key) != getattr(default, key)
            if changed and (self.vehicle != "motorcycle" or pc.kind != "mujoco"):
                raise ValueError(
                    f"plant.{key} belongs to the MuJoCo motorcycle "
                    "(vehicle motorcycle, plant.kind mujoco)"
                )
        if self.estimator.kind == "dkf" and self.vehicle != "unicycle":
            raise ValueError("estimator.kind dkf is defined for the unicycle only")
        return self

    @model_validator(mode="after")
    def _check_perturbations(self) -> Scenario:
        check_perturbations(self)
        return self

    @property
    def state_names(self) -> tuple[str, ...]:
        return STATE_NAMES[self.vehicle]


def _steps(value: float, period: float, what: str, unit: str) -> int:
    """value / period when it is a whole number (>= 0), else ValueError naming `what`."""
    ratio = value / period
    n = round(ratio)
    if abs(ratio - n) > _EXACT * max(1.0, ratio):
        raise ValueError(
            f"{what}: {value:g} s is not a whole number of {unit} ({period:g} s; "
            f"e.g. {math.floor(ratio) * period:.6g} or {(math.floor(ratio) + 1) * period:.6g})"
        )
    return int(n)


def check_perturbations(scn: Scenario) -> None:
    """ValueError, naming the field, for a perturbation the plant cannot take or whose
    timing is not exact: an unknown body, a start at or after the run's end, a duration or
    start not a whole number of physics steps (forces) or control periods (sensors), a
    sensor fault without an estimator or on a channel it does not measure."""
    period, h = 1.0 / scn.controller.rate_hz, scn.plant.timestep
    measured = [
        ch for ch in getattr(scn.estimator, "measure", []) if ch in STATE_NAMES[scn.vehicle]
    ]
    for i, p in enumerate(scn.disturbance.perturbations):
        key = f"disturbance.perturbations.{i}"
        if p.kind not in PLANT_KINDS[scn.plant.kind]:
            raise ValueError(
                f"{key}.kind: plant.kind {scn.plant.kind} cannot take a {p.kind} (it takes "
                f"{', '.join(PLANT_KINDS[scn.plant.kind])})"
            )
        if isinstance(p, PushConfig | GustConfig):
            if p.body not in BODIES[scn.vehicle]:
                raise ValueError(
                    f"{key}.body: {p.body!r} is not a body of the {scn.vehicle} "
                    f"({', '.join(BODIES[scn.vehicle])})"
                )
            _check_window(p.start, p.duration, h, key, "physics steps plant.timestep", scn)
            continue
        if isinstance(p, _ActuatorFault):
            _check_actuator_fault(scn, p, key, period)
            continue
        if isinstance(p, _RoadFeature):
            continue  # placed on the path, and checked there (perturbations.road)
        if not measured:
            raise ValueError(
                f"{key}.kind: a {p.kind} acts on the estimator's measured states; this "
                "scenario measures none (estimator.kind none, or inputs only)"
            )
        for ch in p.channels or []:
            if ch not in measured:
                raise ValueError(
                    f"{key}.channels: {ch!r} is not a measured state ({', '.join(measured)})"
                )
        if isinstance(p, SensorLatencyConfig):
            _check_delay(p.delay, period, f"{key}.delay", scn.duration)
        if isinstance(p, SensorBiasConfig):
            _check_window(p.start, p.duration, period, key, "control periods", scn)
        if isinstance(p, DropoutConfig):
            for j, (start, length) in enumerate(p.windows):
                _steps(start, period, f"{key}.windows.{j}.0", "control periods")
                if length <= 0.0:
                    raise ValueError(f"{key}.windows.{j}.1: the duration must be positive")
                _steps(length, period, f"{key}.windows.{j}.1", "control periods")
                if start >= scn.duration - _EXACT:
                    raise ValueError(
                        f"{key}.windows.{j}.0: {start:g} s is not before the run's end "
                        f"({scn.duration:g} s)"
                    )


def _check_window(
    start: float, duration: float | None, period: float, key: str, unit: str, scn: Scenario
) -> None:
    """ValueError unless a perturbation's [start, start + duration) is whole `unit`s of
    `period` and starts before the run's end (key: the perturbation's, e.g.
    disturbance.perturbations.0)."""
    _steps(start, period, f"{key}.start", unit)
    if duration is not None:
        _steps(duration, period, f"{key}.duration", unit)
    if start >= scn.duration - _EXACT:
        raise ValueError(
            f"{key}.start: {start:g} s is not before the run's end ({scn.duration:g} s)"
        )


def _check_delay(delay: float, period: float, key: str, duration: float) -> None:
    """ValueError unless a latency is a whole number of control periods, at least one,
    shorter than the run."""
    n = _steps(delay, period, key, "control periods")
    if n < 1 or delay >= duration - _EXACT:
        raise ValueError(f"{key}: {delay:g} s must lie in [one period, duration)")


def _check_actuator_fault(scn: Scenario, p: _ActuatorFault, key: str, period: float) -> None:
    """ValueError, naming the field, for an actuator fault on an input the vehicle does
    not have, or whose timing is not whole control periods inside the run."""
    inputs = INPUT_NAMES[scn.vehicle]
    for ch in p.channels or []:
        if ch not in inputs:
            raise ValueError(
                f"{key}.channels: {ch!r} is not a {scn.vehicle} input ({', '.join(inputs)})"
            )
    if isinstance(p, ActuatorLatencyConfig):
        _check_delay(p.delay, period, f"{key}.delay", scn.duration)
        return
    assert isinstance(p, _ActuatorWindow)
    _check_window(p.start, p.duration, period, key, "control periods", scn)


def check_sensor_rates(rates: list[float], control_rate_hz: float, duration: float) -> None:
    """ValueError unless every channel's rate is the control rate divided by a whole number
    (a channel is sampled every n control steps) and at least 1 / duration."""
    for i, rate in enumerate(rates):
        if rate * duration < 1.0 - _EXACT:
            raise ValueError(
                f"estimator.rate_hz.{i}: {rate:g} Hz samples less than once in the run's "
                f"{duration:g} s (at least 1 / duration = {1.0 / duration:.6g} Hz)"
            )
        ratio = control_rate_hz / rate
        if ratio < 1.0 - _EXACT:
            raise ValueError(
                f"estimator.rate_hz.{i}: {rate:g} Hz is faster than controller.rate_hz "
                f"{control_rate_hz:g} (a channel is sampled at most once per control step)"
            )
        if _whole(ratio) is None:
            lo = max(1, math.floor(ratio))
            raise ValueError(
                f"estimator.rate_hz.{i}: {rate:g} Hz is not controller.rate_hz "
                f"{control_rate_hz:g} divided by a whole number (e.g. "
                f"{control_rate_hz / lo:.6g} or {control_rate_hz / (lo + 1):.6g})"
            )


def _whole(ratio: float) -> int | None:
    """round(ratio) when ratio is a whole number >= 1 (to float rounding), else None."""
    n = round(ratio)
    return n if n >= 1 and abs(ratio - n) <= _EXACT * ratio else None


def check_time(duration: float, rate_hz: float, timestep: float) -> tuple[int, int]:
    """(control steps, physics steps per control step), or ValueError when time is not exact.

    The plants run a whole number of physics steps per control step and the loop a whole
    number of control steps, so the simulated time equals `duration` only when
    1 / rate_hz = n * timestep and duration = N / rate_hz for whole n, N.
    """
    period = 1.0 / rate_hz
    per_step = period / timestep
    n = _whole(per_step)
    if per_step < 1.0 - _EXACT:
        raise ValueError(
            f"controller.rate_hz {rate_hz:g} is faster than the physics step "
            f"plant.timestep {timestep:g} s"
        )
    if n is None:
        lo = max(1, math.floor(per_step))
        raise ValueError(
            f"controller.rate_hz {rate_hz:g} and plant.timestep {timestep:g} s: the control "
            f"period is {per_step:.6g} physics steps, not a whole number (rate_hz = "
            f"1 / (n * timestep), e.g. {1.0 / (lo * timestep):.6g} or "
            f"{1.0 / ((lo + 1) * timestep):.6g})"
        )
    if n > MAX_PHYSICS_STEPS_PER_CONTROL:
        raise ValueError(
            f"controller.rate_hz {rate_hz:g} and plant.timestep {timestep:g} s: {n} physics "
            f"steps per control step, more than {MAX_PHYSICS_STEPS_PER_CONTROL}"
        )
    periods = duration * rate_hz
    if periods > 2_000_000:
        raise ValueError("duration * controller.rate_hz exceeds 2e6 control steps")
    steps = _whole(periods)
    if steps is None:
        raise ValueError(
            f"duration {duration:g} s is not a whole number of control periods "
            f"({period:g} s at controller.rate_hz {rate_hz:g}): {periods:.6g} periods"
        )
    return steps, n


def one_line(text: str) -> str:
    """`text` with every character that could end a line or move the cursor escaped
    (newline, carriage return, the other line separators str.splitlines knows, and every
    control or format character) as in Python's repr: an error message stays one line."""
    if text.isprintable():
        return text
    return "".join(
        c
        if c.isprintable() or c == " "
        else c.encode("unicode_escape", "backslashreplace").decode("ascii")
        for c in text
    )


def _loc_parts(loc: tuple[Any, ...]) -> tuple[str, ...]:
    """The scenario's dotted key of a pydantic error location: the tags of the
    discriminated unions (controller.hinf.rho) and validator names are not keys."""
    parts: list[str] = []
    for p in loc:
        text = str(p)
        if text.startswith(("function-", "tagged-union[")):
            continue
        if len(parts) == 1 and parts[0] in KINDS and text in KINDS[parts[0]]:
            continue  # the kind's tag: ("controller", "hinf", "rho") is controller.rho
        if len(parts) >= 2 and parts[-2] == "perturbations" and text in PERTURBATION_KINDS:
            continue  # disturbance.perturbations.0.push.body is ...perturbations.0.body
        parts.append(text)
    return tuple(parts)


def _error_loc(first: Any) -> tuple[str, ...]:
    loc = _loc_parts(tuple(first.get("loc", ())))
    if first.get("type") in ("union_tag_invalid", "union_tag_not_found"):
        loc = (*loc, "kind")
    return loc


def _unknown_key(loc: tuple[str, ...], first: Any) -> str:
    """The message of an unknown key; in controller and estimator, which kind has it."""
    raw = tuple(str(p) for p in first.get("loc", ()))
    if len(loc) == 2 and loc[0] in KINDS and len(raw) == 3 and raw[1] in KINDS[loc[0]]:
        section, key, kind = loc[0], loc[1], raw[1]
        owners = [k for k in KINDS[section] if key in kind_keys(section, k)]
        if owners:
            return (
                f"unknown key for {section}.kind {kind} (a key of "
                f"{section}.kind {' or '.join(owners)})"
            )
        keys = sorted(kind_keys(section, kind) - {"kind"})
        return f"unknown key for {section}.kind {kind} (its keys: {', '.join(keys) or 'none'})"
    return "unknown key"


def _one_line(err: ValidationError) -> str:
    first = err.errors()[0]
    loc_parts = _error_loc(first)
    loc = ".".join(loc_parts)
    msg = str(first.get("msg", "invalid")).removeprefix("Value error, ")
    kind = first.get("type")
    if kind == "extra_forbidden":
        msg = _unknown_key(loc_parts, first)
    elif kind in ("union_tag_invalid", "union_tag_not_found"):
        section = loc_parts[0] if loc_parts else ""
        kinds = list(KINDS.get(section, {}))
        if len(loc_parts) >= 3 and loc_parts[-3] == "perturbations":
            kinds = list(PERTURBATION_KINDS)
        got = first.get("input", {})
        tag = got.get("kind") if isinstance(got, dict) else None
        listed = ", ".join(repr(k) for k in kinds[:-1]) + f" or {kinds[-1]!r}" if kinds else ""
        msg = f"Input should be {listed} (got {tag!r})"
    more = len(err.errors()) - 1
    tail = f" (and {more} more error{'s' if more > 1 else ''})" if more else ""
    return one_line(f"{loc}: {msg}{tail}" if loc else f"{msg}{tail}")


def _first_loc(err: ValidationError) -> tuple[str, ...]:
    return _error_loc(err.errors()[0])


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader; documents are checked by `parse_yaml` before construction."""


class _Refused(Exception):
    """A YAML document that parses but is not acceptable (the message says why)."""


def _check_events(text: str) -> None:
    """Nesting depth from the event stream (the composer recurses; this does not)."""
    depth = 0
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.CollectionStartEvent):
            depth += 1
            if depth > MAX_DEPTH:
                line = event.start_mark.line + 1 if event.start_mark else 0
                raise _Refused(f"nested more than {MAX_DEPTH} levels deep at line {line}")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def _key_name(node: yaml.Node) -> str:
    return str(node.value) if isinstance(node, yaml.ScalarNode) else f"<{node.tag}>"


def _check_nodes(root: yaml.Node) -> None:
    """Duplicate keys (with their dotted path) and the expanded size (aliases included)."""
    size: dict[int, int] = {}
    open_: set[int] = set()

    def walk(node: yaml.Node, where: str) -> int:
        if id(node) in size:  # an alias: counted at its full size again, checked once
            return size[id(node)]
        if id(node) in open_:
            raise _Refused(f"{where or 'the document'}: an alias refers to its own parent")
        open_.add(id(node))
        total = 1
        if isinstance(node, yaml.MappingNode):
            seen: set[tuple[str, str]] = set()
            for key, value in node.value:
                if key.tag == "tag:yaml.org,2002:merge":
                    total += walk(value, where)
                    continue
                name = _key_name(key)
                path = f"{where}.{name}" if where else name
                if isinstance(key, yaml.ScalarNode):
                    if (key.tag, key.value) in seen:
                        line = key.start_mark.line + 1
                        raise _Refused(f"{path}: duplicate key (line {line})")
                    seen.add((key.tag, key.value))
                total += walk(key, where) + walk(value, path)
        elif isinstance(node, yaml.SequenceNode):
            for i, item in enumerate(node.value):
                total += walk(item, f"{where}.{i}" if where else str(i))
        size[id(node)] = total
        if total > MAX_NODES:
            raise _Refused(f"more than {MAX_NODES} values (after expanding aliases)")
        return total

    walk(root, "")


def parse_yaml(text: str) -> Any:
    """One YAML document, read strictly; raises _Refused or yaml.YAMLError.

    Refused: more than one document, nesting deeper than MAX_DEPTH, a key given twice in
    one mapping (at any level), more than MAX_NODES values once aliases are expanded.
    An empty document (or only comments) is None.
    """
    _check_events(text)
    loader = _Loader(text)
    try:
        root = loader.get_single_node()
        if root is None:
            return None
        _check_nodes(root)
        return loader.construct_document(root)
    finally:
        loader.dispose()


def _yaml_error(exc: yaml.YAMLError) -> str:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    where = f" at line {mark.line + 1}" if mark is not None else ""
    return f"not valid YAML{where}" + (f" ({problem})" if problem else "")


def parse_override(text: str) -> tuple[list[str], Any]:
    """'controller.rho=20' -> (['controller', 'rho'], 20); the value is parsed as YAML."""
    if not isinstance(text, str):
        raise ScenarioError(f"override {text!r}: expected a 'KEY=VALUE' string")
    if "=" not in text:
        raise ScenarioError(one_line(f"--set {text!r}: expected KEY=VALUE"))
    key, raw = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ScenarioError(one_line(f"--set {text!r}: empty key"))
    try:
        value = parse_yaml(raw)
    except yaml.YAMLError as exc:
        raise ScenarioError(one_line(f"--set {key}: value is {_yaml_error(exc)}")) from None
    except _Refused as exc:
        raise ScenarioError(one_line(f"--set {key}: value refused: {exc}")) from None
    return parts, value


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply dotted-key overrides to a raw scenario tree (a copy).

    An override of controller.kind or estimator.kind switches the kind: the keys of that
    section that the new kind does not have are dropped, unless an earlier override set
    them (those stay, and are refused as keys of another kind). So
    `--set controller.kind=lqr` on a hinf scenario drops its rho and rho_margin, and
    `--set estimator.kind=none` drops the sensors and the filter's settings.
    """
    import copy

    tree = copy.deepcopy(raw)
    set_by_override: set[tuple[str, ...]] = set()
    for text in overrides:
        parts, value = parse_override(text)
        node: Any = tree
        for p in parts[:-1]:
            if isinstance(node, list):  # a list's entry by its index (perturbations.0.start)
                node = node[_list_index(node, p, parts)]
                continue
            if not isinstance(node, dict):
                raise ScenarioError(one_line(f"--set {'.'.join(parts)}: {p} is not a mapping"))
            node = node.setdefault(p, {})
        if isinstance(node, list):
            node[_list_index(node, parts[-1], parts)] = value
            set_by_override.add(tuple(parts))
            continue
        if not isinstance(node, dict):
            raise ScenarioError(one_line(f"--set {'.'.join(parts)}: parent is not a mapping"))
        if len(parts) == 2 and parts[0] in KINDS and parts[1] == "kind":
            _switch_kind(node, parts[0], value, set_by_override)
        node[parts[-1]] = value
        set_by_override.add(tuple(parts))
    return tree


def _list_index(node: list[Any], p: str, parts: list[str]) -> int:
    """The index p of an entry of the list node, or ScenarioError naming the key."""
    if not p.isdigit() or int(p) >= len(node):
        raise ScenarioError(
            one_line(f"--set {'.'.join(parts)}: {p} is not an index of a list of {len(node)}")
        )
    return int(p)


def _switch_kind(section: dict[str, Any], name: str, kind: Any, kept: set[tuple[str, ...]]) -> None:
    """Drop the keys of `section` (controller | estimator) that kind `kind` lacks and no
    override set (a kind that is not one leaves the section alone: it is refused)."""
    if not isinstance(kind, str) or kind not in KINDS[name]:
        return
    keys = kind_keys(name, kind)
    for key in list(section):
        set_here = any(p[:2] == (name, key) for p in kept)
        if key not in keys and not set_here:
            del section[key]


def validate(raw: Any, *, source: str) -> Scenario:
    """Validate a raw tree; errors become one-line ScenarioErrors naming `source` and the field."""
    if not isinstance(raw, dict):
        raise ScenarioError(one_line(f"{source}: the scenario must be a YAML mapping"))
    try:
        return Scenario.model_validate(raw)
    except ValidationError as err:
        raise ScenarioError(one_line(f"{source}: {_one_line(err)}")) from None


def validate_overridden(raw: dict[str, Any], overrides: list[str], *, source: str) -> Scenario:
    """`raw` with `overrides` applied, validated; an error is blamed on what caused it.

    The override whose key is the failing field (or holds it, or lies under it) is named
    (`--set controler.rho=20: controler: unknown key (on FILE)`); an error of no one key
    (a cross-check) is blamed on the overrides when the file alone validates, else on the
    file.
    """
    tree = apply_overrides(raw, overrides)
    try:
        return Scenario.model_validate(tree)
    except ValidationError as err:
        culprits = _culprits(raw, overrides, _first_loc(err))
        if not culprits:
            raise ScenarioError(one_line(f"{source}: {_one_line(err)}")) from None
        named = " ".join(f"--set {o}" for o in culprits)
        raise ScenarioError(one_line(f"{named}: {_one_line(err)} (on {source})")) from None


def _culprits(raw: dict[str, Any], overrides: list[str], loc: tuple[str, ...]) -> list[str]:
    """The overrides to blame for an error at `loc` (empty: the file's own)."""
    if not overrides:
        return []
    if loc:
        for text in reversed(overrides):
            parts = tuple(parse_override(text)[0])
            n = min(len(parts), len(loc))
            if parts[:n] == loc[:n]:
                return [text]
    try:
        Scenario.model_validate(raw)
    except ValidationError:
        return []
    return list(overrides)


def read_raw(path: Path) -> dict[str, Any]:
    """The raw YAML tree of a scenario file (strict: see `parse_yaml`)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(one_line(f"{path}: file not found")) from None
    except IsADirectoryError:
        raise ScenarioError(one_line(f"{path}: is a folder, not a scenario file")) from None
    except OSError as exc:
        raise ScenarioError(one_line(f"{path}: cannot read ({exc.strerror})")) from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            one_line(f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})")
        ) from None
    try:
        raw = parse_yaml(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(one_line(f"{path}: {_yaml_error(exc)}")) from None
    except _Refused as exc:
        raise ScenarioError(one_line(f"{path}: {exc}")) from None
    if raw is None:
        raise ScenarioError(
            one_line(f"{path}: the file holds no scenario (empty, comments or null)")
        )
    if not isinstance(raw, dict):
        raise ScenarioError(one_line(f"{path}: the scenario must be a YAML mapping"))
    return raw


def load(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Load, override and validate a scenario file; the name defaults to the file's stem."""
    path = Path(path)
    scn = validate_overridden(read_raw(path), list(overrides or []), source=str(path))
    if scn.name is None:
        try:
            stem = check_stem(path.stem)
        except ValueError as exc:
            raise ScenarioError(one_line(f"{path}: name (the file's stem): {exc}")) from None
        scn = scn.model_copy(update={"name": stem})
    return scn


def resolve(source: str | Path) -> Path:
    """The scenario file that `source` names: an existing file path, else a shipped scenario's name.

    A file path wins over a shipped name, so a user's `unicycle_circle` file in the working
    directory is the one that runs.
    """
    from unimoto.harness import shipped

    path = Path(source)
    if path.exists():
        return path
    if path.suffix in (".yaml", ".yml") or len(path.parts) > 1:
        raise ScenarioError(one_line(f"{path}: file not found"))
    named = shipped.scenario_path(str(source))
    if named is not None:
        return named
    raise ScenarioError(
        f"{source}: file not found, and no shipped scenario has that name "
        "(`unimoto list` names them)"
    )


def load_named(source: str | Path, overrides: list[str] | None = None) -> Scenario:
    """`load` of a file path or of a shipped scenario's name (see `resolve`)."""
    return load(resolve(source), overrides)


def to_yaml(scn: Scenario) -> str:
    """The resolved scenario as YAML (recorded with the run)."""
    return yaml.safe_dump(scn.model_dump(mode="json"), sort_keys=False)
