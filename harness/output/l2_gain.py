"""The attenuation a run delivered: the empirical L2 gain from the injected forces to the
weighted tracking error (issue 20; docs/metrics.md).

The H-infinity design of eqs. 7.15 / 7.112 promises ||e||_Q <= rho ||d|| for the
disturbance d of the linearized error system. A run that injects a known disturbance
(pushes and gusts: the .npz's d_wrench, the mean wrench of each control period) measures
what reached the error:

    gain = ||e||_Q / ||d||,  ||e||_Q^2 = sum_k e_k' Q e_k dt,  ||d||^2 = sum_k |d_k|^2 dt

with e_k = x_k - x_ref,k (angles wrapped), Q = diag(q) the controller's state weights
(`controller.q`, the vehicle's default where the controller has none) and d_k the
6-vector (F [N], tau [N m]) held over period k, which moves the state from sample k to
k + 1: the sums pair d_k with e_{k+1}. Over the run, and over the window of each force
perturbation, from its start to the next one's start (or the run's end): what that
push or gust led to. The tracking error the run has without any disturbance (the start-up,
the noise) counts too, so the figure bounds the gain from above.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from unimoto.harness.build import DEFAULT_Q
from unimoto.harness.output.arrays import RunArrays
from unimoto.models.base import FloatArray, Model

FORCE_KINDS = ("push", "gust")


def error_weights(controller: object, vehicle: str) -> tuple[FloatArray, float]:
    """(q, r) of a scenario's controller section (eq. 7.15's weights): its own, else the
    vehicle's default Q and r = 0.1."""
    q = getattr(controller, "q", None)
    r = getattr(controller, "r", None)
    q_arr = np.asarray(q if q is not None else DEFAULT_Q[vehicle], dtype=np.float64)
    return q_arr, float(r) if r is not None else 0.1


def _gain(we: FloatArray, d2: FloatArray, dt: float) -> dict[str, float | None]:
    """The norms and their ratio over periods whose weighted errors are `we` (e' Q e of
    the sample each period leads to) and squared disturbances `d2`."""
    e_norm = math.sqrt(float(np.sum(we)) * dt)
    d_norm = math.sqrt(float(np.sum(d2)) * dt)
    return {
        "e_Q": e_norm,
        "d": d_norm,
        "gain": e_norm / d_norm if d_norm > 0.0 else None,
    }


def l2_gain(
    model: Model,
    arrays: RunArrays,
    q: FloatArray,
    perturbations: list[Any],
    *,
    rho: float | None,
) -> dict[str, Any] | None:
    """The `l2_gain` of the metrics JSON (module text), or None without injected forces.

    perturbations: the scenario's `disturbance.perturbations`; rho: the attenuation level
    the controller was configured with (None for a controller without one)."""
    d = arrays.d_wrench
    if d is None or len(arrays.t) < 2:
        return None
    n = len(arrays.t) - 1  # periods whose next sample was taken
    e = model.error(arrays.x[1 : n + 1], arrays.x_ref[1 : n + 1])
    we = np.sum(q * e * e, axis=1)
    d2 = np.sum(d[:n] ** 2, axis=1)
    dt = float(arrays.t[1] - arrays.t[0])
    forces = sorted(
        (float(p.start), i, p.kind)
        for i, p in enumerate(perturbations)
        if getattr(p, "kind", None) in FORCE_KINDS
    )
    windows = []
    t_end = float(arrays.t[n])
    for j, (start, i, kind) in enumerate(forces):
        stop = forces[j + 1][0] if j + 1 < len(forces) else t_end
        k0, k1 = int(round(start / dt)), int(round(stop / dt))
        k0, k1 = min(k0, n), min(max(k1, k0), n)
        windows.append(
            {"perturbation": i, "kind": kind, "start": start, "end": stop,
             **_gain(we[k0:k1], d2[k0:k1], dt)}
        )  # fmt: skip
    used = arrays.rho_used[np.isfinite(arrays.rho_used)]
    return {
        "run": _gain(we, d2, dt),
        "windows": windows,
        "rho": rho,
        "rho_used_max": float(np.max(used)) if len(used) else None,
        "q": [float(v) for v in q],
    }
