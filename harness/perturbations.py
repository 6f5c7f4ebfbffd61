"""A scenario's perturbations as the records the pipeline's kernels apply them from.

Everything random is drawn here, before the run, each perturbation from its own generator
(`streams`), so a run's other draws do not depend on which perturbations it has:

- push / gust: a `Forces` record (harness/plants/forces.py) installed in the MuJoCo
  plant's record; its advance kernel sets xfrc_applied before every physics step. A push
  of impulse J over T seconds is the force F = J / T over the T / h physics steps of
  [start, start + T); a gust is its wrench times its profile at each physics step
  (`gust_profile`: 1, a sine, or seeded band-limited random wind).
- sensor_latency, dropout, outliers, sensor_bias: the sensors' record
  (harness/pipeline/stages.py `Sensors`: lag, buf, drop, extra), read by the `measure`
  kernel; a bias is its offset in `extra` over its window, an outlier its +-size there.
- bump, roughness, ice: the MuJoCo plant's road (harness/plants/road.py), placed on the reference
  path when the run is built.
- actuator_latency, actuator_stuck, actuator_weak: the run's record (stages.py `Run`:
  act_lag, act_gain, act_stuck), read by the `advance` kernel (`applied_input`).

`describe` lists them, with their parameters, for the metrics JSON.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from unimoto.harness.pipeline.stages import Sensors
from unimoto.harness.plants.forces import Forces
from unimoto.harness.plants.road import RoadGeom, bump_geom, ice_geom, path_length, point_at
from unimoto.harness.scenario import (
    ActuatorLatencyConfig,
    ActuatorStuckConfig,
    ActuatorWeakConfig,
    BumpConfig,
    DropoutConfig,
    GustConfig,
    IceConfig,
    OutliersConfig,
    Perturbation,
    PushConfig,
    RoughnessConfig,
    Scenario,
    SensorBiasConfig,
    SensorLatencyConfig,
)
from unimoto.models.base import FloatArray, Reference
from unimoto.models.errors import ScenarioError

# The scenario's own streams: sensor noise, input noise, odometry noise (harness/loop.py).
BASE_STREAMS = 3


def streams(seed: int, count: int) -> list[np.random.SeedSequence]:
    """The seed's children: BASE_STREAMS of the loop, then one per perturbation.

    SeedSequence.spawn(n)'s first children do not depend on n, so the loop's three streams
    draw what they drew before perturbations existed, and the i-th perturbation draws from
    child BASE_STREAMS + i whatever the others are."""
    return np.random.SeedSequence(seed).spawn(BASE_STREAMS + count)


def _steps(seconds: float, period: float) -> int:
    """A time [s] in whole periods (the scenario checked that it is whole)."""
    return int(round(seconds / period))


def gust_profile(p: GustConfig, n: int, h: float, seq: np.random.SeedSequence) -> FloatArray:
    """g at the n physics steps of a gust's window, step h [s] (GustConfig's text): 1, a
    sine, or the random wind y_{i+1} = a y_i + sqrt(1 - a^2) w_i, a = exp(-2 pi f h), from
    y_0 and w_i standard normal drawn from the gust's own stream (unit variance at every
    step)."""
    if p.shape == "step":
        return np.ones(n)
    if p.shape == "sine":
        return np.sin(2.0 * np.pi * p.frequency * h * np.arange(n))
    # Here, not at the top: scipy.signal costs about half a second to import, and only a
    # random gust needs it (every run imports this module).
    from scipy.signal import lfilter

    w = np.random.default_rng(seq).standard_normal(n)
    if n == 0:
        return w
    a = math.exp(-2.0 * math.pi * p.frequency * h)
    b = math.sqrt(1.0 - a * a)
    rest = lfilter([b], [1.0, -a], w[1:], zi=[a * w[0]])[0]
    return np.concatenate([w[:1], rest])


def forces_record(
    perts: Sequence[Perturbation],
    seeds: Sequence[np.random.SeedSequence],
    *,
    xfrc: np.ndarray,
    body_names: tuple[str, ...],
    timestep: float,
    per_period: int,
    n_steps: int,
    applied: np.ndarray,
) -> Forces:
    """The Forces of the pushes and gusts among perts.

    seeds: the perturbations' own streams (one each, `streams(...)[BASE_STREAMS:]`);
    xfrc (nbody x 6): the plant's MjData.xfrc_applied; body_names: its bodies 1..nbody-1;
    timestep: its physics step h [s]; per_period: physics steps a control period;
    applied (N x 6): where the mean wrench of each period goes (zeroed here).
    """
    body, start, stop, wrench, scales = [], [], [], [], []
    end = n_steps * per_period
    for p, seq in zip(perts, seeds, strict=True):
        if isinstance(p, PushConfig):
            T = p.duration
            # F = J / T, tau = L / T over T / h steps: sum_i h F = J.
            w = np.concatenate([np.asarray(p.impulse), np.asarray(p.angular_impulse)]) / T
            length: int | None = _steps(T, timestep)
        elif isinstance(p, GustConfig):
            w = np.concatenate([np.asarray(p.force), np.asarray(p.torque)])
            length = None if p.duration is None else _steps(p.duration, timestep)
        else:
            continue
        i0 = _steps(p.start, timestep)
        i1 = end if length is None else min(end, i0 + length)
        body.append(body_names.index(p.body) + 1)  # MuJoCo's body id (0 is the world)
        start.append(i0)
        stop.append(i1)
        wrench.append(w.astype(np.float64))
        n = max(i1 - i0, 0)
        scales.append(
            gust_profile(p, n, timestep, seq) if isinstance(p, GustConfig) else np.ones(n)
        )
    applied[:] = 0.0
    i64 = np.int64
    scale = np.zeros((len(scales), max((len(g) for g in scales), default=1) or 1))
    for j, g in enumerate(scales):
        scale[j, : len(g)] = g
    return Forces(
        xfrc=xfrc,
        body=np.array(body, dtype=i64),
        start=np.array(start, dtype=i64),
        stop=np.array(stop, dtype=i64),
        wrench=np.array(wrench, dtype=np.float64).reshape(len(wrench), 6),
        scale=scale,
        step=np.zeros(1, dtype=i64),
        per_period=per_period,
        applied=applied,
    )


def has_forces(scn: Scenario) -> bool:
    """Whether the scenario pushes a body."""
    return any(isinstance(p, PushConfig | GustConfig) for p in scn.disturbance.perturbations)


def sensor_faults(
    s: Sensors,
    scn: Scenario,
    seeds: Sequence[np.random.SeedSequence],
    *,
    n: int,
    n_steps: int,
    dt: float,
) -> Sensors:
    """The sensors' record with the scenario's latency, dropout and outliers.

    seeds: the perturbations' own (`streams(...)[BASE_STREAMS:]`, one per perturbation);
    n: the state size; dt: the control period [s]. A channel list names states; None
    means every state channel. Two latencies on a channel add up.
    """
    k = len(s.idx)
    names = scn.state_names
    lag = np.zeros(k, dtype=np.int64)
    drop = np.zeros((n_steps, k), dtype=np.bool_)
    extra = np.zeros((n_steps, k))
    for p, seq in zip(scn.disturbance.perturbations, seeds, strict=True):
        if not isinstance(
            p, SensorLatencyConfig | DropoutConfig | OutliersConfig | SensorBiasConfig
        ):
            continue
        listed = np.array(
            [p.channels is None or names[int(i)] in p.channels for i in s.idx], dtype=bool
        )
        if isinstance(p, SensorLatencyConfig):
            lag[listed] += _steps(p.delay, dt)
            continue
        if isinstance(p, SensorBiasConfig):
            a = _steps(p.start, dt)
            b = n_steps if p.duration is None else min(n_steps, a + _steps(p.duration, dt))
            extra[a:b, listed] += p.offset
            continue
        rng = np.random.default_rng(seq)
        if isinstance(p, DropoutConfig):
            for start, length in p.windows:
                a = _steps(start, dt)
                drop[a : a + _steps(length, dt), listed] = True
            if p.probability > 0.0:
                # Drawn for every channel, listed or not: the draws do not depend on the list.
                lost = rng.random((n_steps, k)) < p.probability
                drop |= lost & listed
        else:
            hit = rng.random((n_steps, k)) < p.rate
            sign = np.where(rng.random((n_steps, k)) < 0.5, -1.0, 1.0)
            extra += np.where(hit & listed, p.size * sign, 0.0)
    depth = int(lag.max()) + 1 if k else 1
    return s._replace(lag=lag, buf=np.zeros((depth, n)), drop=drop, extra=extra)


def describe(scn: Scenario, placed: Sequence[RoadGeom] = ()) -> list[dict[str, Any]]:
    """Each perturbation with its parameters (the metrics JSON's `perturbations`); a road
    feature also with where `road` placed it (`placed`: x, y [m], heading [rad]; a rough
    stretch's first bump), and a rough stretch with its bumps' `heights` [m]."""
    where = {g.name: g for g in placed}
    out = []
    for i, p in enumerate(scn.disturbance.perturbations):
        d = p.model_dump()
        g = where.get(f"road_{i}", where.get(f"road_{i}_0"))  # a rough stretch: its first
        if g is not None:
            # The crest (bump) or the start (ice) on the path, and the path's heading there.
            x, y = g.pos[0], g.pos[1]
            if g.kind == "box":
                x -= g.size[0] * math.cos(g.heading)
                y -= g.size[0] * math.sin(g.heading)
            d["placed"] = {"x": x, "y": y, "heading": g.heading}
        if isinstance(p, RoughnessConfig):  # the heights drawn: each bump's crest
            bumps = [b for b in placed if b.name.startswith(f"road_{i}_")]
            d["heights"] = [b.pos[2] + b.size[0] for b in bumps]
        random = isinstance(p, DropoutConfig | OutliersConfig | RoughnessConfig) or (
            isinstance(p, GustConfig) and p.shape == "random"
        )
        d["stream"] = BASE_STREAMS + i if random else None
        out.append(d)
    return out


def has_actuator_faults(scn: Scenario) -> bool:
    """Whether the scenario has an actuator fault."""
    kinds = ActuatorLatencyConfig | ActuatorStuckConfig | ActuatorWeakConfig
    return any(isinstance(p, kinds) for p in scn.disturbance.perturbations)


def actuator_faults(
    scn: Scenario, *, input_names: tuple[str, ...], n_steps: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(act_lag (m,), act_gain (n_steps x m), act_stuck (n_steps x m)) of the scenario's
    actuator faults (stages.py `Run`): two latencies on an input add up, two weakenings
    multiply, and a stuck input ignores its gain while stuck."""
    m = len(input_names)
    lag = np.zeros(m, dtype=np.int64)
    gain = np.ones((n_steps, m))
    stuck = np.zeros((n_steps, m), dtype=np.bool_)
    for p in scn.disturbance.perturbations:
        if not isinstance(p, ActuatorLatencyConfig | ActuatorStuckConfig | ActuatorWeakConfig):
            continue
        listed = np.array([p.channels is None or name in p.channels for name in input_names])
        if isinstance(p, ActuatorLatencyConfig):
            lag[listed] += _steps(p.delay, dt)
            continue
        a = _steps(p.start, dt)
        b = n_steps if p.duration is None else min(n_steps, a + _steps(p.duration, dt))
        if isinstance(p, ActuatorStuckConfig):
            stuck[a:b, listed] = True
        else:
            gain[a:b, listed] *= p.gain
    return lag, gain, stuck


def road(scn: Scenario, ref: Reference, *, where: str = "") -> tuple[RoadGeom, ...]:
    """The scenario's bumps, rough stretches and ice patches placed on the path `ref`
    traces over the run (harness/plants/road.py); a rough stretch's heights drawn from its
    own stream. A feature whose `at` is past the path's end is refused (ScenarioError
    naming `where`, the scenario's file, and the field)."""
    perts = scn.disturbance.perturbations
    feats = [
        (i, p)
        for i, p in enumerate(perts)
        if isinstance(p, BumpConfig | RoughnessConfig | IceConfig)
    ]
    if not feats:
        return ()
    s, xy = path_length(ref, scn.duration, 1.0 / scn.controller.rate_hz)
    seeds = streams(scn.seed, len(perts))[BASE_STREAMS:]
    out: list[RoadGeom] = []
    for i, p in feats:
        if p.at > s[-1]:
            key = f"disturbance.perturbations.{i}.at"
            raise ScenarioError(
                f"{where + ': ' if where else ''}{key}: {p.at:g} m is off the map: the "
                f"reference path is {s[-1]:.4g} m long over the run's {scn.duration:g} s"
            )
        name = f"road_{i}"
        if isinstance(p, BumpConfig):
            x, y, heading = point_at(s, xy, p.at)
            kw = dict(height=p.height, length=p.length, width=p.width)
            out.append(bump_geom(name, x, y, heading, **kw))
        elif isinstance(p, RoughnessConfig):
            for j, h in enumerate(roughness_heights(p, seeds[i])):
                x, y, heading = point_at(s, xy, min(p.at + (j + 0.5) * p.wavelength, s[-1]))
                kw = dict(height=h, length=p.wavelength, width=p.width)
                out.append(bump_geom(f"{name}_{j}", x, y, heading, **kw))
        else:
            x, y, heading = point_at(s, xy, p.at)
            out.append(ice_geom(name, x, y, heading, length=p.length, width=p.width, mu=p.mu))
    return tuple(out)


def roughness_heights(p: RoughnessConfig, seq: np.random.SeedSequence) -> FloatArray:
    """The heights [m] of a rough stretch's bumps (RoughnessConfig's text), from its own
    stream `seq`."""
    n = math.floor(p.length / p.wavelength + 1e-9)
    u = np.random.default_rng(seq).random(n)
    return p.amplitude * (0.05 + 0.95 * u)
