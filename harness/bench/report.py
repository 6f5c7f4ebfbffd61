"""The benchmark table; `unimoto bench` (or `python -m unimoto.harness.bench.report`) prints it.

`bench_riccati_compiled` times the compiled Riccati solve (the `SOLVE` entry of
controllers/riccati.py on S of eq. 7.102, checks included) against a bare
scipy.linalg.solve_continuous_are call on the same problem: scipy's own time, none of the
project's checks added to it.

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


def _bare_scipy(pb: _Problem, p: _Point) -> object:
    """A bare scipy.linalg.solve_continuous_are call on eq. 7.102 (B_aug = [B I],
    R = diag(r/2 I, -rho^2 I)): scipy's time alone, no checks."""
    n, m = p.B.shape
    Baug = np.hstack([p.B, np.eye(n)])
    R = np.diag(np.r_[np.full(m, 0.5 * pb.r), np.full(n, -pb.rho * pb.rho)])
    return scipy.linalg.solve_continuous_are(p.A, Baug, pb.Q, R)


def _compiled_solve(pb: _Problem, p: _Point) -> tuple[int, FloatArray]:
    """(code, P) of eq. 7.102 at p by the compiled `SOLVE` entry (fast method, no warm
    start), S built first."""
    from unimoto.controllers import riccati

    S = riccati.riccati_s(p.B, r=pb.r, rho=pb.rho)
    none = np.zeros_like(S)
    out = riccati.SOLVE.run("compiled")(p.A, S, pb.Q, none, False, riccati.FAST, riccati.TOL)
    return int(out[0]), out[1]


def _bench_compiled_problem(pb: _Problem, repeats: int) -> dict[str, float]:
    pts, K = pb.points, len(pb.points)
    _compiled_solve(pb, pts[0])  # compile or load
    diffs = []
    for p in pts:
        status, P = _compiled_solve(pb, p)
        ref = np.asarray(_bare_scipy(pb, p))
        diffs.append(float(np.linalg.norm(P - ref) / np.linalg.norm(ref)) if status == 0 else 1.0)

    def scipy_call(k: int) -> object:
        return _bare_scipy(pb, pts[k % K])

    def compiled_call(k: int) -> object:
        return _compiled_solve(pb, pts[k % K])

    scipy_us = _median_us(scipy_call, repeats)
    fast_us = _median_us(compiled_call, repeats)
    return {
        "n": float(pts[0].A.shape[0]),
        "scipy_bare_us": scipy_us,
        "compiled_us": fast_us,
        "ratio": scipy_us / fast_us,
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


# Each figure's target (the issue's "done" line); the JSON and the table carry them.
TARGETS: dict[str, tuple[str, float]] = {
    "riccati_n3_ratio": (">=", 10.0),
    "riccati_n7_ratio": (">=", 10.0),
    "motorcycle.loop_over_replay": ("<=", 2.5),
    "motorcycle.run_over_replay": ("<=", 3.5),
    "unicycle.loop_over_replay": ("<=", 2.5),
    "unicycle.run_over_replay": ("<=", 3.5),
    "sweep_compiled_over_reference": (">=", 2.5),
    "sweep_jobs2_over_jobs1": (">=", 1.8),
    "peak_rss_mb": ("<=", 400.0),
    "warm_start_s": ("<=", 1.0),
}


def _value(figures: dict[str, Any], key: str) -> float:
    node: Any = figures
    for part in key.split("."):
        node = node[part]
    return float(node)


def _meets(value: float, rule: tuple[str, float]) -> bool:
    op, bound = rule
    return value >= bound if op == ">=" else value <= bound


def run_all(*, quick: bool = False) -> dict[str, Any]:
    """Every figure of `unimoto bench`, measured side by side in this run."""
    import platform
    import tempfile
    from pathlib import Path

    from unimoto.harness.bench.loop import (
        bench_memory,
        bench_sweep,
        bench_vehicle,
        bench_warm_start,
    )

    repeats = 60 if quick else 300
    ric = bench_riccati_compiled(repeats=repeats)
    figures: dict[str, Any] = {
        "riccati_compiled": ric,
        "riccati_python": bench_riccati(repeats=repeats),
    }
    uni, moto = ric["unicycle n=3"], ric[next(k for k in ric if k.endswith("n=7"))]
    figures["riccati_n3_ratio"] = uni["ratio"]
    figures["riccati_n7_ratio"] = moto["ratio"]
    figures.update(bench_warm_start())
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        figures["motorcycle"] = bench_vehicle("motorcycle", out)
        figures["unicycle"] = bench_vehicle("unicycle", out)
        figures.update(bench_sweep(out, cells=4 if quick else 16))
        figures.update(bench_memory(out))
    from unimoto.harness.output.provenance import environment

    env = environment()
    figures["machine"] = {
        "cpu": _cpu_model() or platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "load_average": list(os.getloadavg()),
        # numpy's SIMD (AVX-512 or not: its tan, arctan2, arcsin) and OpenBLAS's kernel
        "numpy_simd": env.get("numpy_simd"),
        "blas_kernel": env.get("blas_kernel"),
    }
    figures["targets"] = {k: {"op": op, "bound": b} for k, (op, b) in TARGETS.items()}
    figures["meets"] = {k: _meets(_value(figures, k), rule) for k, rule in TARGETS.items()}
    return figures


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
    """The benchmark table: each figure, its target, and whether it meets it."""
    rows: list[tuple[str, str, str | None]] = []
    for name, r in f["riccati_compiled"].items():
        rkey = "riccati_n3_ratio" if name.startswith("unicycle") else "riccati_n7_ratio"
        rows.append(
            (
                f"Riccati {name}: compiled {r['compiled_us']:.1f} us vs bare scipy "
                f"{r['scipy_bare_us']:.0f} us",
                f"{r['ratio']:.1f}x",
                rkey,
            )
        )
    for vehicle in ("motorcycle", "unicycle"):
        v = f[vehicle]
        rows += [
            (
                f"{v['scenario']}: loop {v['loop_s']:.2f} s / replay {v['replay_s']:.3f} s",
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
                f"  reference path: loop {v['loop_reference_s']:.2f} s, run "
                f"{v['run_reference_s']:.2f} s, over replay",
                f"{v['loop_reference_over_replay']:.1f}x {v['run_reference_over_replay']:.1f}x",
                None,
            ),
        ]
    rows += [
        (
            f"sweep {f['sweep_cells']} cells jobs 2: reference {f['sweep_reference_j2_s']:.1f} s "
            f"/ compiled {f['sweep_compiled_j2_s']:.1f} s",
            f"{f['sweep_compiled_over_reference']:.2f}x",
            "sweep_compiled_over_reference",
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
        ("peak RSS of a 60 s motorcycle run", f"{f['peak_rss_mb']:.0f} MB", "peak_rss_mb"),
        ("start-up of the kernels, warm cache", f"{f['warm_start_s']:.2f} s", "warm_start_s"),
    ]
    w = max(len(r[0]) for r in rows) + 2
    lines = [f"{'figure'.ljust(w)}{'measured':>13}  target"]
    for label, value, key in rows:
        if key is None:
            lines.append(f"{label.ljust(w)}{value:>13}")
            continue
        op, bound = TARGETS[key]
        ok = "meets" if f["meets"][key] else "MISSES"
        lines.append(f"{label.ljust(w)}{value:>13}  {op} {bound:g}  {ok}")
    m = f["machine"]
    load = ", ".join(f"{x:.1f}" for x in m["load_average"])
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, load {load}")
    lines.append(f"  numpy SIMD {m.get('numpy_simd')}; OpenBLAS kernel {m.get('blas_kernel')}")
    lines += ["", "Python Riccati path (context):", format_riccati(f["riccati_python"])]
    return "\n".join(lines)


def main(*, out: Path | None = None, quick: bool = False, riccati_only: bool = False) -> int:
    """`unimoto bench`: print the table; with `out`, also write the figures as JSON."""
    import json

    if riccati_only:
        figures: dict[str, Any] = {"riccati": bench_riccati(repeats=60 if quick else 300)}
        print(format_riccati(figures["riccati"]))
    else:
        figures = run_all(quick=quick)
        print(format_all(figures))
    if out is not None:
        from unimoto.harness.output.atomic import write_text_atomic

        out.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(out, json.dumps(figures, indent=2) + "\n")
        print(f"figures written: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
