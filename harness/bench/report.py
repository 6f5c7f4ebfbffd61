"""The benchmark table; `unimoto bench` (or `python -m unimoto.harness.bench.report`) prints it.

`bench_riccati_compiled` times the compiled Riccati solve (the `SOLVE` entry of
controllers/riccati.py, checks included, called through its entry point as the loop's
compiled step runs it) against a bare scipy.linalg.solve_continuous_are call on the same
problem, each on its inputs made beforehand: the solvers' own times, none of the project's
checks added to scipy's.

`bench_riccati` times the Riccati solve of the H-infinity controller (eq. 7.102)
at seeded operating points, the way the controller calls it: scipy's CARE (the
baseline), the fast ordered-Schur solver cold, and Newton-Kleinman warm-started
from the P of a nearby operating point (one control step earlier). Problems: the
unicycle (n = 3, m = 2) and the motorcycle (n = 7, m = 2), or a seeded random
7-state system when models/motorcycle.py has no model.
"""

from __future__ import annotations

import gc
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg

from unimoto.controllers.riccati import AreSolution, Method, solve_hinf_are
from unimoto.models import motorcycle, unicycle
from unimoto.models.base import FloatArray

CONTROL_DT = 0.01  # [s] the control period that separates an operating point from its neighbour
N_POINTS = 20  # operating points per problem (timed calls cycle through them)


@dataclass(frozen=True)
class _Point:
    """One operating point (A, B) and its neighbour (A2, B2) one control step later."""

    A: FloatArray
    B: FloatArray
    A2: FloatArray
    B2: FloatArray


@dataclass(frozen=True)
class _Problem:
    name: str
    points: list[_Point]
    Q: FloatArray
    r: float
    rho: float


def _unicycle_problem(rng: np.random.Generator) -> _Problem:
    """Unicycle (eqs. 7.2-7.3) at theta ~ U(-pi, pi), v ~ U(0.5, 2), omega ~ U(-1, 1)."""
    points = []
    for _ in range(N_POINTS):
        x = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        u = np.array([rng.uniform(0.5, 2.0), rng.uniform(-1.0, 1.0)])
        x2 = x + CONTROL_DT * unicycle.f(x, u)
        u2 = u + rng.normal(0.0, 0.01, size=2)
        points.append(_Point(*unicycle.jacobians(x, u), *unicycle.jacobians(x2, u2)))
    return _Problem("unicycle n=3", points, 10.0 * np.eye(3), r=0.1, rho=10.0)


def _seven_state_problem(rng: np.random.Generator) -> _Problem:
    """The motorcycle (v ~ U(3, 6) m/s, quasi-static lean on curvature ~ U(-0.05, 0.05) 1/m),
    or, without a motorcycle model, seeded random 7 x 7 / 7 x 2 systems."""
    points = []
    if hasattr(motorcycle, "motorcycle_model") and hasattr(motorcycle, "lean_for_turn"):
        p = motorcycle.MotorcycleParams()
        model = motorcycle.motorcycle_model(p)
        for _ in range(N_POINTS):
            v, sigma = rng.uniform(3.0, 6.0), rng.uniform(-0.05, 0.05)
            x = np.array(
                [
                    0.0,
                    0.0,
                    rng.uniform(-np.pi, np.pi),
                    motorcycle.lean_for_turn(sigma, v, p),
                    rng.normal(0.0, 0.05),
                    v,
                    math.atan(p.p * sigma),
                ]
            )
            u = rng.normal(0.0, 0.1, size=2)
            x2 = x + CONTROL_DT * model.f(x, u)
            u2 = u + rng.normal(0.0, 0.01, size=2)
            points.append(_Point(*model.jacobians(x, u), *model.jacobians(x2, u2)))
        return _Problem("motorcycle n=7", points, 10.0 * np.eye(7), r=0.1, rho=20.0)
    for _ in range(N_POINTS):
        A = rng.normal(0.0, 1.0, size=(7, 7))
        B = rng.normal(0.0, 1.0, size=(7, 2))  # (A, B) controllable with probability 1
        dA = rng.normal(0.0, 1e-3, size=(7, 7))
        points.append(_Point(A, B, A + dA, B))
    return _Problem("random n=7", points, 10.0 * np.eye(7), r=0.1, rho=10.0)


def _median_us(call: Callable[[int], object], repeats: int) -> float:
    """Median wall time [us] of call(k), k = 0..repeats-1 (one untimed warm-up call)."""
    call(0)
    times = np.empty(repeats)
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for k in range(repeats):
            t0 = time.perf_counter_ns()
            call(k)
            times[k] = time.perf_counter_ns() - t0
    finally:
        if gc_was_enabled:
            gc.enable()
    return float(np.median(times)) * 1e-3


def _bench_problem(pb: _Problem, repeats: int) -> dict[str, float]:
    pts = pb.points
    K = len(pts)

    def solve(
        A: FloatArray, B: FloatArray, *, method: Method = "fast", P0: FloatArray | None = None
    ) -> AreSolution:
        return solve_hinf_are(A, B, pb.Q, r=pb.r, rho=pb.rho, P0=P0, method=method)

    P_cold = [solve(p.A, p.B).P for p in pts]
    P_scipy = [solve(p.A, p.B, method="scipy").P for p in pts]
    P_next_scipy = [solve(p.A2, p.B2, method="scipy").P for p in pts]
    warm = [solve(p.A2, p.B2, P0=P0, method="newton") for p, P0 in zip(pts, P_cold, strict=True)]

    def rel(X: FloatArray, Y: FloatArray) -> float:
        return float(np.linalg.norm(X - Y) / np.linalg.norm(Y))

    def scipy_call(k: int) -> object:
        p = pts[k % K]
        return solve(p.A, p.B, method="scipy")

    def fast_call(k: int) -> object:
        p = pts[k % K]
        return solve(p.A, p.B)

    def warm_call(k: int) -> object:
        p = pts[k % K]
        return solve(p.A2, p.B2, P0=P_cold[k % K], method="newton")

    scipy_us = _median_us(scipy_call, repeats)
    fast_us = _median_us(fast_call, repeats)
    warm_us = _median_us(warm_call, repeats)
    return {
        "n": float(pts[0].A.shape[0]),
        "rho": pb.rho,
        "scipy_us": scipy_us,
        "fast_us": fast_us,
        "warm_us": warm_us,
        "ratio_fast": scipy_us / fast_us,
        "ratio_warm": scipy_us / warm_us,
        "max_rel_diff_fast": max(rel(a, b) for a, b in zip(P_cold, P_scipy, strict=True)),
        "max_rel_diff_warm": max(rel(s.P, b) for s, b in zip(warm, P_next_scipy, strict=True)),
        "warm_iterations_max": float(max(s.iterations for s in warm)),
        "warm_fell_back": float(sum(s.method != "newton" for s in warm)),
    }


def bench_riccati(*, repeats: int = 300, seed: int = 0) -> dict[str, dict[str, float]]:
    """Median microseconds per Riccati solve (eq. 7.102), scipy against fast, per problem.

    Returns {problem name: {"scipy_us", "fast_us" (cold ordered Schur), "warm_us"
    (Newton-Kleinman from the P one control step earlier), "ratio_fast", "ratio_warm"
    (scipy_us / ...), "max_rel_diff_fast", "max_rel_diff_warm" (max over the operating
    points of ||P - P_scipy||_F / ||P_scipy||_F), "warm_iterations_max", "warm_fell_back"
    (warm solves that needed the Schur form), "n", "rho"}}.
    """
    rng = np.random.default_rng(seed)
    problems = [_unicycle_problem(rng), _seven_state_problem(rng)]
    return {pb.name: _bench_problem(pb, repeats) for pb in problems}


def format_riccati(results: dict[str, dict[str, float]]) -> str:
    """The table `main` prints."""
    head = (
        f"{'Riccati solve (median us)':<26}{'scipy':>9}{'fast':>9}{'x':>7}"
        f"{'warm NK':>9}{'x':>7}{'max rel dP':>12}"
    )
    lines = [head, "-" * len(head)]
    for name, r in results.items():
        lines.append(
            f"{name:<26}{r['scipy_us']:>9.1f}{r['fast_us']:>9.1f}{r['ratio_fast']:>7.1f}"
            f"{r['warm_us']:>9.1f}{r['ratio_warm']:>7.1f}"
            f"{max(r['max_rel_diff_fast'], r['max_rel_diff_warm']):>12.1e}"
        )
    return "\n".join(lines)


def _scipy_args(pb: _Problem, p: _Point) -> tuple[FloatArray, ...]:
    """The arguments of scipy.linalg.solve_continuous_are for eq. 7.102 at p: (A, B_aug =
    [B I], Q, R = diag(r/2 I, -rho^2 I))."""
    n, m = p.B.shape
    Baug = np.hstack([p.B, np.eye(n)])
    R = np.diag(np.r_[np.full(m, 0.5 * pb.r), np.full(n, -pb.rho * pb.rho)])
    return p.A, Baug, pb.Q, R


def _solve_args(pb: _Problem, p: _Point) -> tuple[Any, ...]:
    """The arguments of the `SOLVE` entry for eq. 7.102 at p (fast method, no warm start):
    (A, S, Q, P0, have_P0, method, tol)."""
    from unimoto.controllers import riccati

    S = riccati.riccati_s(p.B, r=pb.r, rho=pb.rho)
    return (p.A, S, pb.Q, np.zeros_like(S), False, riccati.FAST, riccati.TOL)


def _bench_compiled_problem(pb: _Problem, repeats: int) -> dict[str, float]:
    """The compiled solve against a bare scipy call, each on its inputs made beforehand (in
    the loop, S is made inside the compiled step): the solvers' own times. The compiled
    solve is called through its entry point (`Entry.caller`), as the loop's step runs it
    without a dispatch. `compiled_s_from_python_us`: with S made from Python at each call
    and the call through the dispatcher (what this figure measured before)."""
    from unimoto.controllers import riccati

    pts, K = pb.points, len(pb.points)
    sargs = [_scipy_args(pb, p) for p in pts]
    cargs = [_solve_args(pb, p) for p in pts]
    solve = riccati.SOLVE.caller("compiled", *cargs[0])  # compile or load
    diffs = []
    for sa, ca in zip(sargs, cargs, strict=True):
        status, P = solve(*ca)[:2]
        ref = np.asarray(scipy.linalg.solve_continuous_are(*sa))
        diffs.append(float(np.linalg.norm(P - ref) / np.linalg.norm(ref)) if status == 0 else 1.0)

    def scipy_call(k: int) -> object:
        return scipy.linalg.solve_continuous_are(*sargs[k % K])

    def compiled_call(k: int) -> object:
        return solve(*cargs[k % K])

    dispatched = riccati.SOLVE.run("compiled")

    def from_python_call(k: int) -> object:
        return dispatched(*_solve_args(pb, pts[k % K]))

    scipy_us = _median_us(scipy_call, repeats)
    fast_us = _median_us(compiled_call, repeats)
    from_python_us = _median_us(from_python_call, repeats)
    return {
        "n": float(pts[0].A.shape[0]),
        "scipy_bare_us": scipy_us,
        "compiled_us": fast_us,
        "ratio": scipy_us / fast_us,
        "compiled_s_from_python_us": from_python_us,
        "ratio_s_from_python": scipy_us / from_python_us,
        "max_rel_diff": max(diffs),
    }


def bench_riccati_compiled(*, repeats: int = 300, seed: int = 0) -> dict[str, dict[str, float]]:
    """Median microseconds per solve of eq. 7.102: the compiled solve (checks included)
    against a bare scipy.linalg.solve_continuous_are call on the same problems.

    Returns {problem name: {"scipy_bare_us", "compiled_us", "ratio", "max_rel_diff" (the
    compiled P against scipy's, over the operating points), "n"}}.
    """
    rng = np.random.default_rng(seed)
    problems = (_unicycle_problem(rng), _seven_state_problem(rng))
    return {pb.name: _bench_compiled_problem(pb, repeats) for pb in problems}


# Each figure's target (issue 19's "done" table; the sweep's from before it); the JSON and
# the table carry them.
TARGETS: dict[str, tuple[str, float]] = {
    "riccati_n3_ratio": (">=", 15.0),
    "riccati_n7_ratio": (">=", 15.0),
    "motorcycle.loop_over_replay": ("<=", 2.2),
    "motorcycle.run_over_replay": ("<=", 2.8),
    "unicycle.loop_over_replay": ("<=", 1.3),
    "unicycle.run_over_replay": ("<=", 1.8),
    "sweep_compiled_over_interpreted": (">=", 2.5),
    "sweep_jobs2_over_jobs1": (">=", 1.8),
    "peak_rss_mb": ("<=", 400.0),
    "cold_start.unicycle.auto.wall_s": ("<=", 20.0),
    "cold_start.motorcycle.auto.wall_s": ("<=", 40.0),
    "warm_start_s": ("<=", 0.5),
    "gym.motorcycle.overhead_us": ("<=", 30.0),
}

# The parts of the bench (`unimoto bench --only PART,...`), in the order they run. The cold
# start runs before the others: its background compiles are killed when it ends, and the
# warm start reads the cache it filled.
PARTS = ("riccati", "cold", "warm", "vehicles", "dispatch", "gym", "sweep", "memory")


def _value(figures: dict[str, Any], key: str) -> float | None:
    node: Any = figures
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return float(node)


def _meets(value: float | None, rule: tuple[str, float]) -> bool | None:
    if value is None:
        return None
    op, bound = rule
    return value >= bound if op == ">=" else value <= bound


def run_all(*, quick: bool = False, parts: tuple[str, ...] = PARTS) -> dict[str, Any]:
    """The figures of `unimoto bench` (the parts asked for), measured side by side in this run."""
    import platform
    import tempfile
    from pathlib import Path

    from unimoto.harness.bench import loop as bl

    repeats = 60 if quick else 300
    figures: dict[str, Any] = {"parts": list(parts)}
    load = {"start": list(os.getloadavg())}
    if "riccati" in parts:
        ric = bench_riccati_compiled(repeats=repeats)
        figures["riccati_compiled"] = ric
        figures["riccati_python"] = bench_riccati(repeats=repeats)
        uni, moto = ric["unicycle n=3"], ric[next(k for k in ric if k.endswith("n=7"))]
        figures["riccati_n3_ratio"] = uni["ratio"]
        figures["riccati_n7_ratio"] = moto["ratio"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        warm_cache = None
        if "cold" in parts:
            cold = bl.bench_cold_start(out)
            figures["cold_start"] = cold
            warm_cache = Path(cold["motorcycle"]["cache"])
            load["after_cold"] = list(os.getloadavg())
        if "warm" in parts:
            figures.update(bl.bench_warm_start(warm_cache))
        if "vehicles" in parts:
            figures["motorcycle"] = bl.bench_vehicle("motorcycle", out)
            figures["unicycle"] = bl.bench_vehicle("unicycle", out)
        if "dispatch" in parts:
            figures["dispatch"] = {v: bl.bench_dispatch(v) for v in ("motorcycle", "unicycle")}
        if "gym" in parts and _has_gymnasium():
            from unimoto.harness.bench.gym import bench_gym

            figures["gym"] = {v: bench_gym(v, out) for v in ("motorcycle", "unicycle")}
        if "sweep" in parts:
            figures.update(bl.bench_sweep(out, cells=4 if quick else 16))
        if "memory" in parts:
            figures.update(bl.bench_memory(out))
    from unimoto.harness.output.provenance import environment

    env = environment()
    load["end"] = list(os.getloadavg())
    figures["machine"] = {
        "cpu": _cpu_model() or platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "load_average": load["end"],
        "load_average_during": load,
        # numpy's SIMD (AVX-512 or not: its tan, arctan2, arcsin) and OpenBLAS's kernel
        "numpy_simd": env.get("numpy_simd"),
        "blas_kernel": env.get("blas_kernel"),
    }
    figures["targets"] = {k: {"op": op, "bound": b} for k, (op, b) in TARGETS.items()}
    figures["meets"] = {k: _meets(_value(figures, k), rule) for k, rule in TARGETS.items()}
    return figures


def _has_gymnasium() -> bool:
    import importlib.util

    return importlib.util.find_spec("gymnasium") is not None


def _cpu_model() -> str | None:
    """The CPU's model name (Linux's /proc/cpuinfo), or None."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def format_all(f: dict[str, Any]) -> str:
    """The benchmark table: each figure measured, its target, and whether it meets it."""
    rows: list[tuple[str, str, str | None]] = []
    for name, r in f.get("riccati_compiled", {}).items():
        rkey = "riccati_n3_ratio" if name.startswith("unicycle") else "riccati_n7_ratio"
        rows.append(
            (
                f"Riccati {name}: compiled {r['compiled_us']:.1f} us vs bare scipy "
                f"{r['scipy_bare_us']:.0f} us (S from Python, dispatched: "
                f"{r['compiled_s_from_python_us']:.1f} us, {r['ratio_s_from_python']:.1f}x)",
                f"{r['ratio']:.1f}x",
                rkey,
            )
        )
    for vehicle in ("motorcycle", "unicycle"):
        if vehicle not in f:
            continue
        v = f[vehicle]
        same = "same" if v["same_rmse_both_backends"] and v["same_x_both_backends"] else "DIFFERENT"
        rows += [
            (
                f"{v['scenario']} ({v['pipeline']}): loop {v['loop_s']:.2f} s / replay "
                f"{v['replay_s']:.3f} s",
                f"{v['loop_over_replay']:.2f}x",
                f"{vehicle}.loop_over_replay",
            ),
            (
                f"  whole run {v['run_s']:.2f} s / replay",
                f"{v['run_over_replay']:.2f}x",
                f"{vehicle}.run_over_replay",
            ),
            (
                f"  gravity off (contact-free) {v['gravity_off_s']:.3f} s: loop / it, run / it",
                f"{v['loop_over_gravity_off']:.1f}x {v['run_over_gravity_off']:.1f}x",
                None,
            ),
            (
                f"  interpreted: loop {v['loop_interpreted_s']:.2f} s, run "
                f"{v['run_interpreted_s']:.2f} s, over replay ({same} figures)",
                f"{v['loop_interpreted_over_replay']:.1f}x {v['run_interpreted_over_replay']:.1f}x",
                None,
            ),
        ]
    for vehicle, d in f.get("dispatch", {}).items():
        rows.append(
            (
                f"{vehicle} step call: dispatcher {d['dispatcher_us']:.1f} us / entry point "
                f"{d['entry_point_us']:.1f} us (loop saves {d['loop_saved_s']:.2f} s)",
                f"{d['dispatcher_over_entry_point']:.2f}x",
                None,
            )
        )
    for vehicle, g in f.get("gym", {}).items():
        same = "the same episode" if g["same_episode"] else "DIFFERENT episodes"
        rows.append(
            (
                f"{vehicle} Gymnasium step() {g['step_us']:.0f} us - pipeline "
                f"{g['pipeline_us']:.0f} us ({same}; made {g['made_overhead_us']:.1f} us)",
                f"{g['overhead_us']:.1f} us",
                f"gym.{vehicle}.overhead_us" if vehicle == "motorcycle" else None,
            )
        )
    if "gym" in f.get("parts", ()) and "gym" not in f:
        rows.append(("Gymnasium step(): not measured (gymnasium is not installed)", "-", None))
    for vehicle, c in f.get("cold_start", {}).items():
        a, comp = c["auto"], c["compiled"]
        rows += [
            (
                f"cold start {VEHICLE_NAMES[vehicle]} (auto, ran {a['backend']})",
                f"{a['wall_s']:.1f} s",
                f"cold_start.{vehicle}.auto.wall_s",
            ),
            (f"  {_where(a)}", "", None),
            (
                f"  cold --backend compiled ({comp['compile_s']:.1f} s compiling)",
                f"{comp['wall_s']:.1f} s",
                None,
            ),
            (f"  {_where(comp)}", "", None),
            (
                f"  then warm: --backend compiled {c['compiled_warm']['wall_s']:.1f} s, auto "
                f"{c['auto_warm']['wall_s']:.1f} s (ran {c['auto_warm']['backend']})",
                "",
                None,
            ),
        ]
    if "sweep_cells" in f:
        rows += [
            (
                f"sweep {f['sweep_cells']} cells jobs 2: interpreted "
                f"{f['sweep_interpreted_j2_s']:.1f} s / compiled {f['sweep_compiled_j2_s']:.1f} s",
                f"{f['sweep_compiled_over_interpreted']:.2f}x",
                "sweep_compiled_over_interpreted",
            ),
            (
                f"  compiled jobs 1 {f['sweep_compiled_j1_s']:.1f} s / jobs 2",
                f"{f['sweep_jobs2_over_jobs1']:.2f}x",
                "sweep_jobs2_over_jobs1",
            ),
            (
                f"  a sweep process: once {f['sweep_once_s']:.2f} s + {f['sweep_cell_s']:.2f} s a "
                "cell; jobs 2 / jobs 1 at most",
                f"{f['sweep_jobs2_bound']:.2f}x",
                None,
            ),
        ]
    elif "sweep" in f.get("parts", ()):
        rows.append(("sweep: not measured (`unimoto sweep` has no kernel --backend)", "-", None))
    if "peak_rss_mb" in f:
        rows.append(
            ("peak RSS of a 60 s motorcycle run", f"{f['peak_rss_mb']:.0f} MB", "peak_rss_mb")
        )
    if "warm_start_s" in f:
        rows.append(
            (
                f"warm start: imports {f['warm_imports_s']:.2f} s + STEP.load "
                f"{f['warm_step_load_s']:.3f} s",
                f"{f['warm_start_s']:.2f} s",
                "warm_start_s",
            )
        )
    lines: list[str] = []
    if rows:
        w = max(len(r[0]) for r in rows if r[1]) + 2
        lines.append(f"{'figure'.ljust(w)}{'measured':>13}  target")
        for label, value, key in rows:
            if key is None:
                lines.append(f"{label.ljust(w)}{value:>13}".rstrip())
                continue
            op, bound = TARGETS[key]
            ok = "meets" if f["meets"][key] else "MISSES"
            lines.append(f"{label.ljust(w)}{value:>13}  {op} {bound:g}  {ok}")
    m = f["machine"]
    during = m.get("load_average_during", {})
    loads = "; ".join(f"{k} " + ", ".join(f"{x:.1f}" for x in v) for k, v in during.items())
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}")
    lines.append(f"  load (1, 5, 15 min): {loads}")
    lines.append(f"  numpy SIMD {m.get('numpy_simd')}; OpenBLAS kernel {m.get('blas_kernel')}")
    if "riccati_python" in f:
        lines += ["", "Python Riccati path (context):", format_riccati(f["riccati_python"])]
    return "\n".join(lines)


VEHICLE_NAMES = {"motorcycle": "motorcycle_lane_change", "unicycle": "unicycle_circle"}


def _where(r: dict[str, Any]) -> str:
    """Where a first result's time went (bench_cold_start)."""
    parts = [
        f"start+imports+exit {r['startup_imports_exit_s']:.1f}",
        f"build {r['build_s']:.1f}",
        f"compile {r['compile_s']:.1f}",
        f"loop {r['loop_s']:.1f}",
        f"outputs {r['outputs_s']:.1f}",
    ]
    what = ", ".join(f"{k} {v:.1f}" for k, v in r["compiled"].items())
    return "s: " + ", ".join(parts) + (f" (compiled: {what})" if what else "")


def main(
    *,
    out: Path | None = None,
    quick: bool = False,
    riccati_only: bool = False,
    parts: tuple[str, ...] = PARTS,
) -> int:
    """`unimoto bench`: print the table; with `out`, also write the figures as JSON."""
    import json

    if riccati_only:
        figures: dict[str, Any] = {"riccati": bench_riccati(repeats=60 if quick else 300)}
        print(format_riccati(figures["riccati"]))
    else:
        figures = run_all(quick=quick, parts=parts)
        print(format_all(figures))
    if out is not None:
        from unimoto.harness.output.atomic import write_text_atomic

        out.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out, json.dumps(figures, indent=2) + "\n")
        print(f"figures written: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
