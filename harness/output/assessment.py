"""A run's assessment beyond the time-indexed RMSE: the metrics JSON entries and the
per-step series of filter consistency, path-frame errors, effort and the attenuation
check (docs/metrics.md defines every figure with its formula).

Each entry is computed from the float64 arrays of a run by the pure functions of
consistency.py, path_frame.py, effort.py and attenuation.py; this module only picks
the inputs (which state is the heading, which entries are angles, what R is) and
names the outputs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from unimoto.harness.output import attenuation as att
from unimoto.harness.output import consistency as cons
from unimoto.harness.output.arrays import RunArrays, tracking_errors
from unimoto.harness.output.effort import effort
from unimoto.harness.output.path_frame import (
    DEFAULT_WINDOW_S,
    path_frame_errors,
    window_samples,
)
from unimoto.models.base import FloatArray, wrap_angle

HEADING_NAMES = ("theta", "psi")


@dataclass(frozen=True)
class Assessment:
    """entries: metrics JSON entries by name; series: (N,) per-step series by name
    (nan where undefined), for the recording and the plots."""

    entries: dict[str, Any] = field(default_factory=dict)
    series: dict[str, FloatArray] = field(default_factory=dict)


def _rms(v: FloatArray) -> float:
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v**2))) if len(v) else math.nan


def _max_abs(v: FloatArray) -> float:
    v = v[np.isfinite(v)]
    return float(np.max(np.abs(v))) if len(v) else math.nan


def innovations(
    z: FloatArray, x_prior: FloatArray, P_prior: FloatArray, meas_std: FloatArray,
    angle_states: Sequence[int],
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """(nu (N x n), S (N x n x n)): nu = z - x^- on the measured entries (nan elsewhere,
    angle entries wrapped), S = P^- + R on the measured block, R = diag(meas_std^2)."""
    nu = np.asarray(z - x_prior, dtype=np.float64)
    if angle_states:
        idx = list(angle_states)
        nu[:, idx] = wrap_angle(nu[:, idx])
    R = np.diag(np.nan_to_num(np.asarray(meas_std, dtype=np.float64) ** 2))
    S = np.asarray(P_prior + R[None], dtype=np.float64)
    return nu, S


def consistency_assessment(
    *,
    state_names: Sequence[str],
    angle_states: Sequence[int],
    x: FloatArray,
    x_hat: FloatArray,
    P_hat: FloatArray,
    z: FloatArray,
    x_prior: FloatArray,
    P_prior: FloatArray,
    meas_std: FloatArray,
) -> Assessment:
    """NEES of the estimate after each update (whole state and by group) and NIS of each
    update's innovations, against their 95 % chi-square bands."""
    e = np.asarray(x_hat - x, dtype=np.float64)
    if angle_states:
        idx = list(angle_states)
        e[:, idx] = wrap_angle(e[:, idx])
    n = len(state_names)
    nees = cons.nees(e, P_hat)
    nu, S = innovations(z, x_prior, P_prior, meas_std, angle_states)
    nis, dof = cons.nis(nu, S)
    groups = cons.nees_by_group(e, P_hat, cons.state_groups(tuple(state_names)))
    nees_lo, nees_hi = cons.chi2_band(n)
    nis_lo, nis_hi = cons.chi2_band(np.maximum(dof, 1))
    nis_lo = np.where(dof > 0, nis_lo, np.nan)
    nis_hi = np.where(dof > 0, nis_hi, np.nan)
    c_nees, c_nis = cons.consistency(nees, n), cons.consistency(nis, dof)
    entry = {
        "nees": c_nees.as_dict(),
        "nees_by_group": {k: v.as_dict() for k, v in groups.items()},
        "nis": c_nis.as_dict(),
    }
    flat = {
        "nees": c_nees.ratio,
        "nis": c_nis.ratio,
        "nees_outside": 1.0 - c_nees.inside,
        "nis_outside": 1.0 - c_nis.inside,
    }
    series = {
        "nees": nees,
        "nees_lo": np.full(len(nees), float(nees_lo)),
        "nees_hi": np.full(len(nees), float(nees_hi)),
        "nis": nis,
        "nis_dof": dof.astype(np.float64),
        "nis_lo": nis_lo,
        "nis_hi": nis_hi,
    }
    return Assessment({"estimator_consistency": entry, "consistency": flat}, series)


def heading_index(state_names: Sequence[str]) -> int | None:
    """Index of the heading state (theta or psi), None when the model has none."""
    for name in HEADING_NAMES:
        if name in state_names:
            return list(state_names).index(name)
    return None


def path_frame_assessment(
    *,
    state_names: Sequence[str],
    t: FloatArray,
    x: FloatArray,
    x_ref: FloatArray,
    window_s: float = DEFAULT_WINDOW_S,
) -> Assessment:
    """Cross-track error, heading relative to the path and along-track lag against the
    reference path (the reference positions at the control steps)."""
    ih = heading_index(state_names)
    if ih is None or len(t) < 2:
        return Assessment()
    dt = float(np.median(np.diff(t)))
    pf = path_frame_errors(
        x[:, :2], x[:, ih], x_ref[:, :2], x_ref[:, ih], window=window_samples(window_s, dt)
    )
    values = {"cross_track": pf.cross_track, "heading": pf.heading, "lag": pf.lag}
    entry = {
        "window_s": window_s,
        "at_edge_steps": int(np.count_nonzero(pf.at_edge)),
        "max_abs": {k: _max_abs(v) for k, v in values.items()},
        "mean": {
            k: float(np.nanmean(v)) if np.isfinite(v).any() else math.nan for k, v in values.items()
        },  # fmt: skip
    }
    series = {f"path_{k}": v for k, v in values.items()}
    return Assessment(
        {"path_rmse": {k: _rms(v) for k, v in values.items()}, "path_frame": entry}, series
    )


def effort_assessment(
    *,
    input_names: Sequence[str],
    t: FloatArray,
    u: FloatArray,
    u_min: FloatArray | None = None,
    u_max: FloatArray | None = None,
    at_limit: np.ndarray | None = None,
) -> Assessment:
    """Integral of u_i^2, RMS input rate and steps at a limit, per input."""
    ef = effort(t, u, u_min=u_min, u_max=u_max, at_limit=at_limit)
    names = list(input_names)
    entry = {
        "integral_u2": dict(zip(names, map(float, ef.integral_u2), strict=True)),
        "rms_rate": dict(zip(names, map(float, ef.rms_rate), strict=True)),
        "at_limit": dict(zip(names, map(int, ef.at_limit), strict=True)),
        "at_limit_any": ef.at_limit_any,
        "limits_known": u_min is not None or u_max is not None or at_limit is not None,
        "steps": ef.steps,
    }
    return Assessment({"effort": entry})


def attenuation_assessment(
    *,
    angle_states: Sequence[int],
    t: FloatArray,
    e: FloatArray,
    u: FloatArray,
    u_ref: FloatArray,
    P: FloatArray,
    A: FloatArray,
    B: FloatArray,
    Q: FloatArray,
    rho: FloatArray,
    L: FloatArray | None,
) -> Assessment:
    """The running inequality of eq. 7.112 with the controller's per-step P, A, B, rho."""
    if len(t) < 2 or not np.isfinite(P[: len(t) - 1]).any():
        return Assessment()
    ck = att.attenuation_check(
        t, e, u, u_ref, P, A, B, Q, rho[: len(t) - 1], L=L, angle_states=angle_states
    )
    summary = ck.summary()
    d_norm = np.concatenate((np.sqrt(np.einsum("ki,ki->k", ck.d, ck.d)), [np.nan]))
    series = {"att_lhs": ck.lhs, "att_rhs": ck.rhs, "att_d_norm": d_norm}
    return Assessment(
        {"attenuation": {"rho_min": summary["rho_min"]}, "attenuation_check": summary}, series
    )


def merge(*parts: Assessment) -> Assessment:
    """One Assessment of several (names do not collide by construction)."""
    entries: dict[str, Any] = {}
    series: dict[str, FloatArray] = {}
    for p in parts:
        entries.update(p.entries)
        series.update(p.series)
    return Assessment(entries, series)


def assess(
    arrays: RunArrays,
    *,
    window_s: float = DEFAULT_WINDOW_S,
    u_min: FloatArray | None = None,
    u_max: FloatArray | None = None,
) -> Assessment:
    """Every assessment the arrays of a run allow: path frame and effort always, filter
    consistency with an estimator's covariances, the attenuation check with a Riccati
    controller's per-step P, A, B. u_min, u_max: the controller's input box, if any."""
    a = arrays
    parts = [
        path_frame_assessment(
            state_names=a.state_names, t=a.t, x=a.x, x_ref=a.x_ref, window_s=window_s
        ),
        effort_assessment(
            input_names=a.input_names, t=a.t, u=a.u, u_min=u_min, u_max=u_max, at_limit=a.at_limit
        ),
    ]
    if (
        a.x_hat is not None
        and a.P_hat is not None
        and a.z_meas is not None
        and a.x_prior is not None
        and a.P_prior is not None
        and a.meas_std is not None
    ):
        parts.append(
            consistency_assessment(
                state_names=a.state_names,
                angle_states=a.angle_states,
                x=a.x,
                x_hat=a.x_hat,
                P_hat=a.P_hat,
                z=a.z_meas,
                x_prior=a.x_prior,
                P_prior=a.P_prior,
                meas_std=a.meas_std,
            )
        )
    if (
        a.P_ctrl is not None
        and a.A_lin is not None
        and a.B_lin is not None
        and a.ctrl_Q is not None
    ):
        parts.append(
            attenuation_assessment(
                angle_states=a.angle_states,
                t=a.t,
                e=tracking_errors(a),
                u=a.u,
                u_ref=a.u_ref,
                P=a.P_ctrl,
                A=a.A_lin,
                B=a.B_lin,
                Q=a.ctrl_Q,
                rho=a.rho_used,
                L=a.ctrl_L,
            )
        )
    return merge(*parts)
