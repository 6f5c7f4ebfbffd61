"""Benchmarks of the per-step work; `python -m unimoto.harness.bench.report` prints the table.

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


TARGETS = {
    "riccati_n3_ratio": (">=", 10.0),
    "riccati_n7_ratio": (">=", 10.0),
    "run_over_bare": ("<=", 3.0),
    "recording_share": ("<=", 0.10),
    "sweep_speedup": (">=", 1.7),
    "peak_rss_mb": ("<=", 400.0),
}


def _meets(value: float, rule: tuple[str, float]) -> bool:
    op, bound = rule
    return value >= bound if op == ">=" else value <= bound


def run_all(*, quick: bool = False) -> dict[str, Any]:
    """Every figure of `unimoto bench`, measured side by side in this run."""
    import platform
    import tempfile
    from pathlib import Path

    from unimoto.harness.bench.loop import bench_memory, bench_run, bench_sweep

    ric = bench_riccati(repeats=60 if quick else 300)
    figures: dict[str, Any] = {"riccati": ric}
    uni, moto = ric["unicycle n=3"], ric[next(k for k in ric if k.endswith("n=7"))]
    figures["riccati_n3_ratio"] = uni["scipy_us"] / uni["fast_us"]
    figures["riccati_n7_ratio"] = moto["scipy_us"] / moto["fast_us"]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        figures.update(bench_run(out))
        figures.update(bench_sweep(out, cells=4 if quick else 8))
        figures.update(bench_memory(out))
    figures["machine"] = {
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }
    figures["meets"] = {k: _meets(float(figures[k]), rule) for k, rule in TARGETS.items()}
    return figures


def format_all(f: dict[str, Any]) -> str:
    """The benchmark table: each figure, its target, and whether it meets it."""
    rows: list[tuple[str, str, str | None]] = [
        ("Riccati fast vs scipy, n=3", f"{f['riccati_n3_ratio']:.1f}x", "riccati_n3_ratio"),
        ("Riccati fast vs scipy, n=7", f"{f['riccati_n7_ratio']:.1f}x", "riccati_n7_ratio"),
        (
            f"30 s motorcycle run {f['run_fast_s']:.2f} s / bare MuJoCo {f['bare_mujoco_s']:.3f} s",
            f"{f['run_over_bare']:.1f}x",
            "run_over_bare",
        ),
        (
            f"  same run, solver scipy {f['run_scipy_s']:.2f} s",
            f"{f['run_scipy_over_bare']:.1f}x",
            None,
        ),
        (
            f"recording share of the run ({f['recording_s']:.3f} s)",
            f"{100 * f['recording_share']:.1f} %",
            "recording_share",
        ),
        (
            f"sweep, jobs 2 {f['sweep_jobs2_s']:.1f} s vs jobs 1 {f['sweep_jobs1_s']:.1f} s",
            f"{f['sweep_speedup']:.2f}x",
            "sweep_speedup",
        ),
        ("peak RSS of a 60 s motorcycle run", f"{f['peak_rss_mb']:.0f} MB", "peak_rss_mb"),
    ]
    w = max(len(r[0]) for r in rows) + 2
    lines = [format_riccati(f["riccati"]), "", f"{'figure'.ljust(w)}{'measured':>10}  target"]
    for label, value, key in rows:
        if key is None:
            lines.append(f"{label.ljust(w)}{value:>10}")
            continue
        op, bound = TARGETS[key]
        ok = "meets" if f["meets"][key] else "MISSES"
        target = f"{100 * bound:g} %" if key == "recording_share" else f"{bound:g}"
        lines.append(f"{label.ljust(w)}{value:>10}  {op} {target}  {ok}")
    m = f["machine"]
    lines.append(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}")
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
        out.write_text(json.dumps(figures, indent=2) + "\n")
        print(f"figures written: {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
