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
    y left, z up from the axle (the default: above the seat, 0.9 m above the ground)."""


class ReferenceConfig(_Strict):
    path: str = "circle"
    """unicycle: circle | eight | curve | parking | waypoints;
    motorcycle: lane_change | circle | slalom | overtake | waypoints."""
    speed: Num = Field(1.0, gt=0.0, le=40.0)
    """Nominal speed along the path [m/s]."""
    size: Num | None = Field(None, gt=0.0)
    """Characteristic size [m] (circle radius, eight half-width, ...); None: the path's default."""
    waypoints: list[tuple[Num, Num]] | None = None
    """With path: waypoints, the [x, y] points [m] smoothed into a C2 curve."""

    @model_validator(mode="after")
    def _waypoints_given(self) -> ReferenceConfig:
        if self.path == "waypoints" and (self.waypoints is None or len(self.waypoints) < 2):
            raise ValueError("path 'waypoints' needs reference.waypoints with at least 2 points")
        return self


# "package.module:attribute[.attribute]": Python identifiers joined by dots, one colon.
_DOTTED = r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*"
PLUGIN_FACTORY = re.compile(rf"{_DOTTED}:{_DOTTED}")


def _factory_syntax(v: str) -> str:
    if not PLUGIN_FACTORY.fullmatch(v):
        raise ValueError(f"{v!r} is not of the form 'package.module:attribute'")
    return v


PluginFactory = Annotated[str, AfterValidator(_factory_syntax)]


def _check_plugin_keys(role: str, kind: str, factory: str | None, params: dict[str, Any]) -> None:
    """factory with kind plugin and only then; params only with a factory."""
    if kind == "plugin" and factory is None:
        raise ValueError(f"{role}.kind plugin needs {role}.factory ('package.module:attribute')")
    if kind != "plugin" and factory is not None:
        raise ValueError(f"{role}.factory is for {role}.kind plugin, not {kind}")
    if kind != "plugin" and params:
        raise ValueError(f"{role}.params is for {role}.kind plugin, not {kind}")


class ControllerConfig(_Strict):
    kind: Literal["hinf", "flatness", "lqr", "none", "plugin"] = "hinf"
    """hinf: nonlinear H-infinity (Sect. 7.2.4); flatness: Sect. 7.3.2; lqr: rho -> infinity;
    none: no feedback, inputs held at the reference's feedforward; plugin: the object that
    `factory` returns (unimoto.harness.plugins)."""
    factory: PluginFactory | None = None
    """With kind plugin: "package.module:attribute", a callable importable where the run
    runs, called with a ControllerContext (unimoto.harness.plugins)."""
    params: dict[str, Any] = Field(default_factory=dict)
    """With kind plugin: free-form parameters handed to the factory (ctx.params)."""
    rate_hz: Num = Field(100.0, gt=0.0, le=10000.0)
    r: Num = Field(0.1, gt=0.0)
    """Input weight r of eq. 7.15."""
    rho: Num = Field(10.0, gt=0.0)
    """Attenuation level rho of eq. 7.15."""
    q: list[Num] | None = None
    """Diagonal of Q in the model's state order; None: the vehicle's default."""
    feedforward: bool = True
    """False: the literal law u = -(1/r) B'P e of eq. 7.27 (no reference feedforward)."""
    on_infeasible: Literal["error", "hold", "raise_rho"] = "raise_rho"
    rho_margin: Num = Field(1.5, ge=1.0)
    """raise_rho uses the smallest feasible rho times this margin."""
    solver: Literal["fast", "scipy"] = "fast"
    poles: tuple[Num, Num] = (-2.0, -3.0)
    """Flatness only: closed-loop poles of each double integrator (eq. 7.55) [1/s]."""
    xi_min: Num = Field(0.1, gt=0.0)
    """Flatness only: smallest |xi| [m/s] before the singularity guard clamps it."""
    model_terms: list[Literal["gyroscopic", "crown", "lean_steer"]] = Field(default_factory=list)
    """Motorcycle on the MuJoCo plant only: terms added to the seed's point-mass model for
    the controller, the filter and the reference. gyroscopic: the wheels' spin torque
    (kappa = I_s / (m h r_w), read from the MJCF); crown: the leaned tyre's contact shift
    (kappa += a / (h - a), a = w^2 / r the tyre's crown radius, read from the MJCF);
    lean_steer: curvature tan(delta) / (p cos(phi)). Empty (the default): the seed's
    corrected model."""

    @model_validator(mode="after")
    def _check(self) -> ControllerConfig:
        _check_plugin_keys("controller", self.kind, self.factory, self.params)
        if self.q is not None and any(not (v > 0.0 and math.isfinite(v)) for v in self.q):
            raise ValueError("controller.q entries must be positive and finite")
        if any(p >= 0.0 for p in self.poles):
            raise ValueError("controller.poles must be negative")
        return self


class EstimatorConfig(_Strict):
    kind: Literal["none", "ekf", "dkf", "hinf", "ukf", "plugin"] = "none"
    """none: the controller sees the true state; plugin: the object that `factory` returns."""
    factory: PluginFactory | None = None
    """With kind plugin: "package.module:attribute", called with an EstimatorContext."""
    params: dict[str, Any] = Field(default_factory=dict)
    """With kind plugin: free-form parameters handed to the factory (ctx.params)."""
    measure: list[str] = Field(default_factory=lambda: ["x", "y"])
    """Measured channels, by the model's state names; on the unicycle also its inputs:
    v (wheel odometry) and omega (yaw-rate gyro), used in the estimator's prediction."""
    noise_std: list[Num] = Field(default_factory=lambda: [0.02, 0.02])
    """Standard deviation of each measured channel, in the channel's unit."""
    rate_hz: list[Num] | None = None
    """Sample rate of each channel [Hz]; None: every control step."""
    process_var: Num | list[Num] | None = None
    """Process noise: variance per second of each state (one number, or one per state)
    for ekf, hinf and ukf (0.1, their default, is the seed's 1e-3 per step at 100 Hz);
    white-acceleration intensity [m^2/s^3] per axis for dkf (default 0.05).
    None: the filter's default."""
    theta: Num = Field(0.0, ge=0.0)
    """H-infinity Kalman filter only: the theta of eq. 7.115."""
    initial_std: Num = Field(0.5, gt=0.0)
    """Initial standard deviation of every state of the estimate."""

    @model_validator(mode="after")
    def _check(self) -> EstimatorConfig:
        _check_plugin_keys("estimator", self.kind, self.factory, self.params)
        if len(self.noise_std) != len(self.measure):
            raise ValueError(
                f"estimator.noise_std has {len(self.noise_std)} entries "
                f"for {len(self.measure)} measured channels"
            )
        if any(not (s > 0.0) for s in self.noise_std):
            raise ValueError("estimator.noise_std entries must be positive")
        if self.rate_hz is not None:
            if len(self.rate_hz) != len(self.measure):
                raise ValueError("estimator.rate_hz needs one rate per measured channel")
            if any(not (r > 0.0) for r in self.rate_hz):
                raise ValueError("estimator.rate_hz entries must be positive")
        pv = self.process_var
        if pv is not None and any(not (v > 0.0) for v in (pv if isinstance(pv, list) else [pv])):
            raise ValueError("estimator.process_var must be positive")
        if len(set(self.measure)) != len(self.measure):
            raise ValueError("estimator.measure lists a channel twice")
        return self


class DisturbanceConfig(_Strict):
    """External disturbances of the true plant (the seed's Table 7.2)."""

    input_noise_std: list[Num] | None = None
    """Per-input standard deviation of white noise added to the applied input (seeded)."""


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
    """Offset of the true start from the reference, by state name."""
    controller: ControllerConfig = ControllerConfig()
    estimator: EstimatorConfig = EstimatorConfig()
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
        for key in self.initial_error:
            if key not in names:
                raise ValueError(f"initial_error.{key} is not a {self.vehicle} state ({names})")
        inputs = INPUT_NAMES[self.vehicle] if self.vehicle == "unicycle" else ()
        for ch in self.estimator.measure:
            if ch not in names and ch not in inputs:
                raise ValueError(
                    f"estimator.measure: {ch!r} is not a {self.vehicle} state or measurable "
                    f"input ({', '.join(names + inputs)})"
                )
        if self.controller.q is not None and len(self.controller.q) != len(names):
            raise ValueError(
                f"controller.q has {len(self.controller.q)} entries, "
                f"the {self.vehicle} has {len(names)} states"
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

    @property
    def state_names(self) -> tuple[str, ...]:
        return STATE_NAMES[self.vehicle]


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


def _fmt_loc(loc: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in loc if p not in ("function-after",))


def _one_line(err: ValidationError) -> str:
    first = err.errors()[0]
    loc = _fmt_loc(tuple(first.get("loc", ())))
    msg = str(first.get("msg", "invalid")).removeprefix("Value error, ")
    if first.get("type") == "extra_forbidden":
        msg = "unknown key"
    more = len(err.errors()) - 1
    tail = f" (and {more} more error{'s' if more > 1 else ''})" if more else ""
    return f"{loc}: {msg}{tail}" if loc else f"{msg}{tail}"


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
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ScenarioError(f"--set {text!r}: empty key")
    try:
        value = parse_yaml(raw)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"--set {key}: value is {_yaml_error(exc)}") from None
    except _Refused as exc:
        raise ScenarioError(f"--set {key}: value refused: {exc}") from None
    return parts, value


def apply_overrides(raw: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply dotted-key overrides to a raw scenario tree (a copy)."""
    import copy

    tree = copy.deepcopy(raw)
    for text in overrides:
        parts, value = parse_override(text)
        node: Any = tree
        for p in parts[:-1]:
            if not isinstance(node, dict):
                raise ScenarioError(f"--set {'.'.join(parts)}: {p} is not a mapping")
            node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ScenarioError(f"--set {'.'.join(parts)}: parent is not a mapping")
        node[parts[-1]] = value
    return tree


def validate(raw: Any, *, source: str) -> Scenario:
    """Validate a raw tree; errors become one-line ScenarioErrors naming `source` and the field."""
    if not isinstance(raw, dict):
        raise ScenarioError(f"{source}: the scenario must be a YAML mapping")
    try:
        return Scenario.model_validate(raw)
    except ValidationError as err:
        raise ScenarioError(f"{source}: {_one_line(err)}") from None


def read_raw(path: Path) -> dict[str, Any]:
    """The raw YAML tree of a scenario file (strict: see `parse_yaml`)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ScenarioError(f"{path}: is a folder, not a scenario file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from None
    try:
        raw = parse_yaml(text)
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: {_yaml_error(exc)}") from None
    except _Refused as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    if raw is None:
        raise ScenarioError(f"{path}: the file holds no scenario (empty, comments or null)")
    if not isinstance(raw, dict):
        raise ScenarioError(f"{path}: the scenario must be a YAML mapping")
    return raw


def load(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Load, override and validate a scenario file; the name defaults to the file's stem."""
    path = Path(path)
    raw = apply_overrides(read_raw(path), overrides or [])
    scn = validate(raw, source=str(path))
    if scn.name is None:
        try:
            stem = check_stem(path.stem)
        except ValueError as exc:
            raise ScenarioError(f"{path}: name (the file's stem): {exc}") from None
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
        raise ScenarioError(f"{path}: file not found")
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
