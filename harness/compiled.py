"""The compiled path: whether it runs, and compiling (or loading) its kernels once.

The built-in controllers and estimators have compiled twins (controllers/compiled,
estimators/compiled) that give the reference implementation's results bit for bit (every
shipped scenario, full length, metrics and trajectories: tests/test_compiled_path.py).
UNIMOTO_COMPILED=1 in the environment runs them, UNIMOTO_COMPILED=0 the reference path
(the pure-Python code); unset, DEFAULT decides. A plugin, or a component without a twin,
runs its Python code either way; the metrics say which parts ran compiled.

numba compiles a kernel at its first call and keeps it on disk (models/compiled/jit.py says
where). `warm()` tests the cache; when it is cold it compiles every kernel, with the
argument types the loops use, printing one line on stderr, so no run nor forked sweep
worker compiles in the middle of a loop. With a warm cache `apply` loads only the kernels
of the path a run takes (`load`, by group: the stage loop's, the fused loop's, the
compiled motorcycle plant's, the unicycle's whole step), before its loop starts.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from unimoto.harness.build import Setup
from unimoto.models.base import FloatArray

ENV = "UNIMOTO_COMPILED"
# The path a run takes when ENV is not set: "1" compiled, "0" the reference path.
DEFAULT = "1"

_warm_s: float | None = None


def enabled() -> bool:
    """Whether runs take the compiled path: UNIMOTO_COMPILED=1 or 0, else DEFAULT."""
    return os.environ.get(ENV, DEFAULT).strip().lower() not in ("0", "false", "no", "off", "")


def warm_seconds() -> float | None:
    """Seconds the last `warm()` of this process took (None before)."""
    return _warm_s


def warm() -> float:
    """Compile the kernels if the disk cache lacks them; returns the seconds it took.

    The first call of a process does the work; later calls return at once. With a warm
    cache it loads one kernel (the test of the cache) and leaves the rest to `load`, which
    `apply` calls for the kernels a run takes; with a cold one it compiles all of them, so
    that no later process, nor a forked worker, compiles inside a run.
    """
    global _warm_s
    if _warm_s is not None:
        return 0.0
    t0 = time.perf_counter()
    from unimoto.estimators.compiled import propagation
    from unimoto.models import vehicles
    from unimoto.models.compiled import jit

    x3, u2 = np.array([0.0, 0.0, 0.1]), np.array([1.0, 0.1])
    propagation.transition(vehicles.UNICYCLE, np.zeros(6), x3, u2, 0.01)
    cold = sum(propagation.transition.stats.cache_misses.values()) > 0
    if cold:
        where = jit.cache_dir() or "__pycache__ beside the installed sources"
        print(
            f"unimoto: compiling the per-step kernels (once, about a minute; cached in {where})",
            end="",
            file=sys.stderr,
            flush=True,
        )
        for group in GROUPS:
            load(group)
    _warm_s = time.perf_counter() - t0
    if cold:
        print(f" done in {_warm_s:.1f} s", file=sys.stderr, flush=True)
    return _warm_s


# The kernels by the loop that calls them: the stage loop's, the fused loop's, and the
# compiled MuJoCo plants' (the motorcycle's, its whole fused step included, and the
# unicycle's whole fused step).
GROUPS = ("stage", "fused", "motorcycle", "unicycle")
_loaded: set[str] = set()


def load(group: str) -> None:
    """Compile or load (from the disk cache) the kernels of `group` (GROUPS), once a process."""
    if group in _loaded:
        return
    calls = {
        "stage": _call_stage,
        "fused": _call_fused,
        "motorcycle": _call_plants,
        "unicycle": _call_unicycle_step,
    }
    calls[group]()
    _loaded.add(group)


def _groups(setup: Setup) -> tuple[str, ...]:
    """The kernel groups a run of the compiled `setup` calls (a run the fused loop refuses
    loads the stage loop's at their first call, from the cache)."""
    from unimoto.harness import fused
    from unimoto.harness.plants.motorcycle.plant import MujocoMotorcyclePlant
    from unimoto.harness.plants.unicycle import MujocoUnicyclePlant

    kind = type(setup.plant)
    plant = ("motorcycle",) if kind is MujocoMotorcyclePlant else ()  # its stage loop's too
    if not fused.eligible(setup):
        return ("stage", *plant)
    whole = plant or (("unicycle",) if kind is MujocoUnicyclePlant else ())
    sensors = setup.sensors
    odometry = setup.estimator is not None and sensors is not None and len(sensors.inputs.idx)
    return (*plant, "fused") if (odometry or not whole) else whole


def _call_stage() -> None:
    """One call of each stage-loop kernel with the loop's argument types."""
    from unimoto.controllers.compiled import flatness, hinf
    from unimoto.controllers.compiled import riccati as cr
    from unimoto.estimators.compiled import ekf, hinf_kf, observability
    from unimoto.models import vehicles

    prm = np.array([1.4, 0.6, 0.55, 9.81, 0.0, 0.0])
    x = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 4.0, 0.0])
    u = np.array([0.0, 0.01])
    mask = vehicles.angle_flags(vehicles.MOTORCYCLE)
    Q = np.eye(7)
    idx = np.array([0, 1], dtype=np.int64)
    z = np.zeros(2)
    R = np.eye(2) * 0.01
    P = np.eye(7)
    inf = np.full(2, np.inf)
    hinf.step(
        vehicles.MOTORCYCLE, prm, mask, x, u, x, u, True, Q, 0.1, 10.0, 2, 1.5, False, Q,
        math.nan, -inf, inf, cr.RULES,
    )  # fmt: skip
    ekf.predict(vehicles.MOTORCYCLE, prm, mask, x, P, u, 0.01, Q, 0.01)
    ekf.update(mask, x, P, z, idx, R)
    hinf_kf.predict(vehicles.MOTORCYCLE, prm, mask, x, P, u, 0.01, Q, 0.01)
    hinf_kf.update(mask, x, P, z, idx, R, 0.0, P)
    observability.unobservable_at(vehicles.MOTORCYCLE, prm, x, u, np.eye(7)[:2], 1e-9)
    v2 = np.zeros(2)
    flatness.step(x[:3].copy(), v2, False, v2, v2, v2, 1.0, 6.0, 5.0, 0.01, 0.1)


def _one_body() -> tuple[Any, Any]:
    """A one-body model with a free joint at rest, and its data: what the plant kernels'
    warm-up calls run on."""
    import mujoco

    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
    )
    return m, mujoco.MjData(m)


def _call_plants() -> None:
    """One call of each plant kernel, on a one-body model (no physics step taken)."""
    from unimoto.harness.plants.compiled import motorcycle

    m, d = _one_body()
    motorcycle.state(d.xpos, d.xmat, d.qvel, d.qpos, 1, 1, 0, 0, np.empty(7), np.empty(2))
    _call_motorcycle_step(m, d)
    acts = np.zeros(3, dtype=np.int64)
    motorcycle.advance(
        m._address, d._address, np.zeros(1), d.xmat, 1, 0.3, 0.03, 0.0, 0.0, 0.0, 0.0, 0.0,
        0.001, 0, acts, np.zeros(1), np.zeros((4, 3)), np.zeros(3, dtype=bool),
    )  # fmt: skip


def _call_fused() -> None:
    """One call of the fused step (harness/fused.py's argument types; its position error
    check returns at once, so the arrays' contents do not matter) and of the filters'
    predictions it is paired with."""
    from unimoto.controllers.compiled import fused
    from unimoto.controllers.compiled import riccati as cr
    from unimoto.estimators.compiled import ekf, hinf_kf
    from unimoto.models import vehicles

    prm = np.array([1.4, 0.6, 0.55, 9.81, 0.0, 0.0])
    x = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 4.0, 0.0])
    u = np.array([0.0, 0.01])
    mask = vehicles.angle_flags(vehicles.MOTORCYCLE)
    Q = np.eye(7)
    ekf.predict(vehicles.MOTORCYCLE, prm, mask, x, Q, u, 0.01, Q, 0.01)
    hinf_kf.predict(vehicles.MOTORCYCLE, prm, mask, x, Q, u, 0.01, Q, 0.01)

    n, m = len(x), len(u)
    i = np.zeros(2, dtype=np.int64)
    f1, f2, f3 = np.zeros(n), np.zeros((2, n)), np.zeros((2, n, n))
    b = np.zeros(2, dtype=bool)
    far = np.array([1e3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    fused.decide(
        0, far, vehicles.MOTORCYCLE, prm, mask, fused.HINF_KF, f1, Q.copy(), i, np.ones(2), i,
        b, np.zeros(2), np.eye(2), 0.0, Q, np.zeros((2, n)), np.zeros(n + 1, dtype=np.int64),
        f1, u, True, Q, 1.0, 10.0, 2, 1.5, np.full(m, -np.inf), np.full(m, np.inf), cr.RULES,
        Q.copy(), u.copy(), np.zeros(2), f2, f3, f2, f3, f2, np.zeros((2, 2)), np.zeros(2), b,
        f3, f3, np.zeros((2, n, m)), np.zeros((2, m)), 100.0,
    )  # fmt: skip


def twin(obj: object) -> object | None:
    """The compiled twin of a built-in controller or estimator, configured as `obj` (its
    attributes copied), or None when it has none (a plugin, another class, a model without
    kernels, options the kernels do not cover)."""
    from unimoto.controllers.compiled.flatness import CompiledFlatnessController
    from unimoto.controllers.compiled.hinf import CompiledHinfController, CompiledLqrController
    from unimoto.controllers.flatness import FlatnessController
    from unimoto.controllers.hinf import HinfController, LqrController
    from unimoto.estimators.compiled.ekf import CompiledEKF
    from unimoto.estimators.compiled.hinf_kf import CompiledHInfinityKF
    from unimoto.estimators.dkf import DerivativeFreeKF
    from unimoto.estimators.ekf import EKF
    from unimoto.estimators.hinf_kf import HInfinityKF
    from unimoto.estimators.ukf import UKF
    from unimoto.models.vehicles import encode

    kind = type(obj)  # exact classes only: a subclass may change what a step does
    if kind in (DerivativeFreeKF, UKF):  # written as kernels: the object runs them itself
        return obj if getattr(obj, "backend", None) == "compiled" else None
    table: dict[type, type] = {
        HinfController: CompiledHinfController,
        LqrController: CompiledLqrController,
        FlatnessController: CompiledFlatnessController,
        EKF: CompiledEKF,
        HInfinityKF: CompiledHInfinityKF,
    }
    if kind not in table:
        return None
    model = getattr(obj, "model", None)
    if model is not None and encode(model) is None:
        return None
    if isinstance(obj, HinfController) and (obj.L is not None or obj.solver != "fast"):
        return None
    out: Any = object.__new__(table[kind])
    out.__dict__.update(obj.__dict__)
    prepare = getattr(out, "_prepare", None)
    if prepare is not None:
        prepare()
    return out


Unobservable = Callable[[FloatArray, FloatArray], tuple[str, ...]]


@dataclass(frozen=True)
class CompiledSetup:
    """A setup with its built-in parts swapped for their compiled twins.

    setup: the run's setup (controller and estimator replaced where a twin exists).
    parts: which parts run compiled, among "controller", "estimator", "observability".
    unobservable: the compiled observability test (x (n,), u_prev (m,)) -> unobservable
        state names, or None (the loop runs the Python one).
    """

    setup: Setup
    parts: tuple[str, ...]
    unobservable: Unobservable | None


def apply(setup: Setup) -> CompiledSetup:
    """The compiled path of `setup` when `enabled()`, else the setup unchanged.

    Kernels are compiled or loaded first (`warm`), so no compile happens inside the loop.
    """
    if not enabled():
        return CompiledSetup(setup, (), None)
    from unimoto.models.vehicles import encode

    warm()
    parts: list[str] = []
    controller = twin(setup.controller)
    if controller is not None:
        parts.append("controller")
    estimator = twin(setup.estimator) if setup.estimator is not None else None
    if estimator is not None:
        parts.append("estimator")
    unobservable = None
    enc = encode(setup.model)
    if setup.estimator is not None and setup.sensors is not None and enc is not None:
        unobservable = _observability_test(enc, setup.model.state_names, setup.sensors.idx)
        parts.append("observability")
    new = dataclasses.replace(
        setup,
        controller=setup.controller if controller is None else controller,  # type: ignore[arg-type]
        estimator=setup.estimator if estimator is None else estimator,  # type: ignore[arg-type]
    )
    for group in _groups(new):
        load(group)
    return CompiledSetup(new, tuple(parts), unobservable)


def _observability_test(
    enc: tuple[int, FloatArray], names: tuple[str, ...], idx: np.ndarray
) -> Unobservable:
    """`observability.unobservable_states` of the model linearized at (x, u), compiled."""
    from unimoto.estimators.compiled.observability import unobservable_at

    code, prm = enc
    C = np.ascontiguousarray(np.eye(len(names))[idx])

    seen: dict[bytes, tuple[str, ...]] = {}  # the names of each verdict, made once

    def test(x: FloatArray, u: FloatArray) -> tuple[str, ...]:
        flags = unobservable_at(
            code,
            prm,
            np.ascontiguousarray(x, dtype=np.float64),
            np.ascontiguousarray(u, dtype=np.float64),
            C,
            1e-9,
        )
        key = flags.tobytes()
        out = seen.get(key)
        if out is None:
            out = seen[key] = tuple(n for n, f in zip(names, flags, strict=True) if f)
        return out

    return test


def _step_args(n: int, nu: int) -> tuple[Any, ...]:
    """The arguments of a whole-step kernel after its plant tuple (rows, sens, filt, ctl,
    pred, spent, ts), with harness/fused.py's types, for 2 steps of an n-state, nu-input
    model (the kernels sample only on these: no decision, no physics step)."""
    from unimoto.controllers.compiled import riccati as cr

    N = 2
    i64, b = np.zeros(3, dtype=np.int64), np.zeros(3, dtype=bool)
    f1, f2, f3 = np.zeros(N), np.zeros((N, n)), np.zeros((N, n, n))
    rows = (np.arange(N, dtype=np.float64), f2.copy(), np.zeros((N, 2)), np.zeros((N, 1, 3)),
            np.zeros((N, 1, 4)), np.zeros((N, nu), dtype=bool), f2, np.zeros((N, nu)),
            np.zeros((N, 2)), np.zeros((N, nu)), False)  # fmt: skip
    sens = (i64, np.zeros(3), i64, b)
    filt = (0, np.zeros(n), np.eye(n), np.eye(3), 0.0, np.eye(n), np.zeros((3, n)),
            np.zeros(n + 1, dtype=np.int64))  # fmt: skip
    Q, v = np.eye(n), np.zeros(nu)
    ctl = (1, np.zeros(6), np.zeros(n, dtype=bool), True, Q, 1.0, 10.0, 2, 1.5, v, v,
           cr.RULES, Q, v, np.zeros(2), f2, f3, f2, f3, f2, np.zeros((N, 2)), f1,
           np.zeros(N, dtype=bool), f3, f3, np.zeros((N, n, nu)), np.zeros((N, nu)),
           f1)  # fmt: skip
    pred = (0, Q, 0.0, 0.01)
    return rows, sens, filt, ctl, pred, np.zeros(3), np.zeros(2, dtype=np.int64)


def _call_motorcycle_step(m: Any, d: Any) -> None:
    """One call of the motorcycle's fused step with harness/fused.py's argument types, on
    the one-body model `m` (it samples only: no decision, no physics step)."""
    from unimoto.harness.plants.compiled import motorcycle_step as ms

    i64, b = np.zeros(3, dtype=np.int64), np.zeros(3, dtype=bool)
    ints = np.array([1, 1, 0, 0, 1, time.CLOCK_MONOTONIC], dtype=np.int64)
    plant = (
        m._address, d._address, d.xpos, d.xmat, d.xquat, d.qvel, d.qpos, d.ctrl,
        d.actuator_force, d.warning.number, i64, np.ones(1, dtype=bool), ints, np.ones(6),
        np.zeros(3), i64, np.zeros((4, 3)), np.empty(7), np.empty(2), b,
    )  # fmt: skip
    geoms = np.zeros((0, 2), dtype=np.int32)
    ms.control_step(0, True, False, geoms, plant, *_step_args(7, 2))


def _call_unicycle_step() -> None:
    """One call of the unicycle's fused step with harness/fused.py's argument types, on a
    one-body model with a free joint at rest (it samples only)."""
    from unimoto.harness.plants.compiled import unicycle_step as us

    m, d = _one_body()
    ints = np.array([0, 0, 1, time.CLOCK_MONOTONIC, 50], dtype=np.int64)
    plant = (
        m._address, d._address, d.qpos, d.qvel, d.xpos, d.xquat, d.ctrl, d.actuator_force,
        d.warning.number, np.zeros(3, dtype=np.int64), ints, np.array([0.1, 0.3, 0.04, 0.5, 1e3]),
        np.zeros(2), np.zeros(1), np.zeros(2, dtype=np.int64), np.zeros((4, 2)),
        np.zeros(1, dtype=bool),
    )  # fmt: skip
    geoms = np.zeros((0, 2), dtype=np.int32)
    us.control_step(0, True, False, geoms, plant, *_step_args(3, 2))
