"""Run metrics (docs/metrics.md), computed from the float64 arrays of a run."""

from __future__ import annotations

from typing import Any

import numpy as np

from unimoto.controllers.hinf import riccati_stats
from unimoto.harness.output.arrays import RunArrays
from unimoto.models.base import FloatArray, Model


def _rms(e: FloatArray) -> FloatArray:
    if len(e) == 0:
        return np.full(e.shape[1:], np.nan)
    return np.asarray(np.sqrt(np.mean(e**2, axis=0)))


def _by_name(names: tuple[str, ...], values: FloatArray) -> dict[str, float]:
    return {n: float(v) for n, v in zip(names, values, strict=True)}


def tracking_metrics(model: Model, arrays: RunArrays, *, duration: float) -> dict[str, Any]:
    """RMSE over the run (Table 7.1), late RMSE (t > duration/2), max |error|, control effort.

    Angles are wrapped before they are squared. Samples with a non-finite state
    (a run that blew up) are left out, so a failed run still reports what it had.
    """
    ok = np.all(np.isfinite(arrays.x), axis=1)
    e = model.error(arrays.x[ok], arrays.x_ref[ok])
    t = arrays.t[ok]
    late = t > duration / 2.0
    du = arrays.u[ok] - arrays.u_ref[ok]
    finite_u = np.all(np.isfinite(du), axis=1)
    out: dict[str, Any] = {
        "rmse": _by_name(model.state_names, _rms(e)),
        "late_rmse": _by_name(model.state_names, _rms(e[late])),
        "max_abs_error": _by_name(
            model.state_names, np.max(np.abs(e), axis=0) if len(e) else np.full(model.n, np.nan)
        ),
        "control_effort": {
            "rms_u": _by_name(model.input_names, _rms(arrays.u[ok][finite_u])),
            "rms_feedback": _by_name(model.input_names, _rms(du[finite_u])),
        },
    }
    if arrays.x_hat is not None:
        ok_hat = ok & np.all(np.isfinite(arrays.x_hat), axis=1)
        eh = model.error(arrays.x_hat[ok_hat], arrays.x[ok_hat])
        out["estimation_rmse"] = _by_name(model.state_names, _rms(eh))
        if arrays.vel_hat is not None:
            ok_v = ok_hat & np.all(np.isfinite(arrays.vel_hat), axis=1)
            ev = arrays.vel_hat[ok_v] - arrays.vel[ok_v]
            out["velocity_estimation_rmse"] = _by_name(("x_dot", "y_dot"), _rms(ev))
    return out


def riccati_metrics(arrays: RunArrays) -> dict[str, Any]:
    """Riccati figures over the run (controllers.hinf.riccati_stats): solves, infeasible
    steps, median solve time [us], largest rho used (None when not finite: none, or LQR)."""
    s = riccati_stats(arrays.solve_us, arrays.feasible, arrays.rho_used)
    return {
        "solves": s.solves,
        "infeasible": s.infeasible,
        "median_us": s.median_us if np.isfinite(s.median_us) else None,
        "rho_used_max": s.rho_used_max if np.isfinite(s.rho_used_max) else None,
    }


def clean(value: Any) -> Any:
    """Replace non-finite floats by None so the metrics are strict JSON."""
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    if isinstance(value, float | np.floating):
        f = float(value)
        return f if np.isfinite(f) else None
    if isinstance(value, np.integer):
        return int(value)
    return value
