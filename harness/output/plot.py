"""PNG figures of one run in the seed's style (Figs. 7.2, 7.6-7.9, 7.31-7.32), and of
its assessment (filter consistency, path-frame errors, the attenuation check).

Reference red dotted, true blue solid, estimate green dashed: told apart by line style
as well as colour. Every axis carries its unit, every line a legend entry, and the
error plots say their sign convention. Figures are built on
`matplotlib.figure.Figure` with the Agg canvas: no pyplot state, no screen.
Each figure has a fixed size in pixels (`figure_pixels`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from unimoto.harness.output.arrays import RunArrays, on_reference_branch, tracking_errors
from unimoto.harness.output.assessment import Assessment, assess

DPI = 100
PATH_SIZE_IN = (6.0, 6.0)  # [in] width, height of the x-y figure
PANEL_WIDTH_IN = 8.0  # [in] width of the time-series figures
ROW_HEIGHT_IN = 1.8  # [in] height per subplot row of the time-series figures
MIN_HEIGHT_IN = 3.0

REF, TRUE, EST = "red", "blue", "green"
FORCE = "orange"  # the intervals of injected forces (pushes, gusts)
REF_LS, TRUE_LS, EST_LS = ":", "-", "--"
BAND = "gray"

KINDS = ("path", "states", "errors", "inputs")
# Figures of the assessment, written when the run has their data.
CHECK_KINDS = ("consistency", "path_frame", "attenuation")

# Units of the paper models' states and inputs (unicycle, car-like unicycle, motorcycle).
UNITS = {
    "x": "m",
    "y": "m",
    "theta": "rad",
    "psi": "rad",
    "phi": "rad",
    "delta": "rad",
    "phi_dot": "rad/s",
    "v": "m/s",
    "omega": "rad/s",
    "v_dot": "m/s^2",
    "delta_dot": "rad/s",
}
ERROR_SIGN = "error = true - reference (angles wrapped to [-pi, pi))"


def unit(name: str) -> str:
    """The unit of a state or input by its name ("-" when unknown)."""
    return UNITS.get(name, "-")


def legend_outside(ax: Axes) -> None:
    """The legend beside the axes, right of the plot area, one entry a row, so that it
    never covers a trace (constrained layout makes room for it)."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize="x-small")


_legend = legend_outside

# Where the x and y spans of a path differ more than this factor, equal axes would draw it
# as a line (a 3.5 m lane change over 150 m): each axis is then scaled to its own span.
MAX_ASPECT = 4.0
MIN_SPAN_M = 0.5  # [m] the smallest span an axis is scaled to (a straight line stays readable)


def set_path_limits(ax: Axes, paths: Sequence[np.ndarray]) -> bool:
    """Scale the x-y axes to the paths (each (N x 2) [m]): equal axes where the spans are
    comparable, else each axis over its own span with a margin, and the y label says
    "not to scale". Returns True when the axes are equal."""
    pts = np.concatenate([np.asarray(p, dtype=np.float64)[:, :2] for p in paths])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return False
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.maximum(hi - lo, MIN_SPAN_M)
    if span.max() / span.min() <= MAX_ASPECT:
        ax.set_aspect("equal", adjustable="datalim")
        return True
    mid, pad = (lo + hi) / 2.0, 0.55 * span * np.array([1.04, 1.2])
    ax.set_xlim(mid[0] - pad[0], mid[0] + pad[0])
    ax.set_ylim(mid[1] - pad[1], mid[1] + pad[1])
    ax.set_ylabel(f"{ax.get_ylabel()} (not to scale)")
    return False


def _has_riccati(arrays: RunArrays) -> bool:
    return bool(np.isfinite(arrays.rho_used).any() or np.isfinite(arrays.solve_us).any())


def _rows(kind: str, arrays: RunArrays) -> int:
    match kind:
        case "states" | "errors":
            return len(arrays.state_names)
        case "inputs":
            return len(arrays.input_names) + (2 if _has_riccati(arrays) else 0)
        case "consistency" | "attenuation":
            return 2
        case "path_frame":
            return 3
        case _:
            raise ValueError(f"no rows for figure kind {kind!r}")


def figure_pixels(kind: str, arrays: RunArrays) -> tuple[int, int]:
    """(height, width) in pixels of the figure `kind` ("path", "states", "errors", "inputs")."""
    if kind == "path":
        w, h = PATH_SIZE_IN
    else:
        w, h = PANEL_WIDTH_IN, max(MIN_HEIGHT_IN, ROW_HEIGHT_IN * _rows(kind, arrays))
    return round(h * DPI), round(w * DPI)


def _figure(kind: str, arrays: RunArrays) -> Figure:
    h, w = figure_pixels(kind, arrays)
    fig = Figure(figsize=(w / DPI, h / DPI), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def path_figure(arrays: RunArrays, *, title: str = "") -> Figure:
    """The x-y plane: reference (red dotted), true path (blue), estimate (green dashed),
    start (blue dot); Fig. 7.2a."""
    fig = _figure("path", arrays)
    ax = fig.add_subplot()
    ax.plot(arrays.x_ref[:, 0], arrays.x_ref[:, 1], color=REF, lw=2.0, ls=REF_LS, label="reference")
    ax.plot(arrays.x[:, 0], arrays.x[:, 1], color=TRUE, lw=1.2, ls=TRUE_LS, label="true")
    if arrays.x_hat is not None:
        ax.plot(
            arrays.x_hat[:, 0], arrays.x_hat[:, 1], color=EST, lw=1.0, ls=EST_LS, label="estimate"
        )
    ax.plot(arrays.x[:1, 0], arrays.x[:1, 1], "o", color=TRUE, ms=5, label="start (true)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    set_path_limits(ax, [arrays.x_ref, arrays.x])
    ax.grid(True, alpha=0.3)
    # Below the plot: beside it would take a third of a square figure.
    ax.legend(
        loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize="small", borderaxespad=0
    )
    if title:
        ax.set_title(title)
    return fig


def force_windows(arrays: RunArrays) -> list[tuple[float, float]]:
    """The time intervals [t0, t1) over which a force was injected (the .npz's d_wrench
    nonzero over whole control periods), merged where consecutive; none without forces."""
    d = arrays.d_wrench
    if d is None or len(arrays.t) < 2:
        return []
    on = np.any(d[: len(arrays.t) - 1] != 0.0, axis=1)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    t = arrays.t
    return [(float(t[a]), float(t[b])) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _mark_forces(ax: Axes, windows: list[tuple[float, float]]) -> None:
    """Shade each injected force's interval (orange), labelled once."""
    for i, (t0, t1) in enumerate(windows):
        ax.axvspan(
            t0, t1, color=FORCE, alpha=0.35, lw=0, label="injected force" if i == 0 else None
        )


def _stack(fig: Figure, rows: int) -> list[Axes]:
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    return list(axes)


def states_figure(arrays: RunArrays, *, title: str = "") -> Figure:
    """Each state against its setpoint (red) and estimate (green dashed); Figs. 7.2b, 7.32."""
    fig = _figure("states", arrays)
    t, n = arrays.t, len(arrays.state_names)
    true = on_reference_branch(arrays, arrays.x)  # angles without 2 pi jumps
    est = None if arrays.x_hat is None else on_reference_branch(arrays, arrays.x_hat)
    windows = force_windows(arrays)
    for i, (ax, name) in enumerate(zip(_stack(fig, n), arrays.state_names, strict=True)):
        ax.plot(t, arrays.x_ref[:, i], color=REF, lw=2.0, ls=REF_LS, label="reference")
        ax.plot(t, true[:, i], color=TRUE, lw=1.0, ls=TRUE_LS, label="true")
        if est is not None:
            ax.plot(t, est[:, i], color=EST, lw=1.0, ls=EST_LS, label="estimate")
        _mark_forces(ax, windows)
        ax.set_ylabel(f"{name} [{unit(name)}]")
        _legend(ax)
    if title:
        fig.suptitle(title)
    return fig


def errors_figure(
    arrays: RunArrays, *, title: str = "", angle_states: Sequence[int] | None = None
) -> Figure:
    """Tracking error of each state, true - reference, angles wrapped; Fig. 7.8."""
    fig = _figure("errors", arrays)
    e = tracking_errors(arrays, angle_states=angle_states)
    n = len(arrays.state_names)
    windows = force_windows(arrays)
    for i, (ax, name) in enumerate(zip(_stack(fig, n), arrays.state_names, strict=True)):
        ax.plot(arrays.t, e[:, i], color=TRUE, lw=1.0, label=f"{name} - {name}_ref")
        ax.axhline(0.0, color="k", lw=0.5, label="zero")
        _mark_forces(ax, windows)
        ax.set_ylabel(f"e_{name} [{unit(name)}]")
        _legend(ax)
    fig.suptitle(f"{title}: {ERROR_SIGN}" if title else ERROR_SIGN)
    return fig


def inputs_figure(arrays: RunArrays, *, title: str = "") -> Figure:
    """Applied inputs (blue) and feedforward (red dashed), then rho used and solve time; 7.31b."""
    fig = _figure("inputs", arrays)
    axes = _stack(fig, _rows("inputs", arrays))
    t = arrays.t
    m = len(arrays.input_names)
    for j, name in enumerate(arrays.input_names):
        axes[j].plot(t, arrays.u[:, j], color=TRUE, lw=1.0, ls=TRUE_LS, label="applied")
        axes[j].plot(t, arrays.u_ref[:, j], color=REF, lw=1.5, ls=REF_LS, label="feedforward")
        axes[j].set_ylabel(f"{name} [{unit(name)}]")
        _legend(axes[j])
    if _has_riccati(arrays):
        axes[m].plot(t, arrays.rho_used, color=TRUE, lw=1.0, label="rho used")
        bad = ~np.asarray(arrays.feasible, dtype=bool)
        if bad.any():
            axes[m].plot(t[bad], arrays.rho_used[bad], "x", color=REF, ms=4, label="infeasible")
        axes[m].set_ylabel("rho [-]")
        _legend(axes[m])
        axes[m + 1].plot(t, arrays.solve_us, color="gray", lw=0.8, label="Riccati solve time")
        axes[m + 1].set_ylabel("solve [us]")
        _legend(axes[m + 1])
    if title:
        fig.suptitle(title)
    return fig


def _band_fraction(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> str:
    ok = np.isfinite(v) & np.isfinite(lo) & np.isfinite(hi)
    if not ok.any():
        return "no samples"
    return f"{100.0 * np.mean((v[ok] >= lo[ok]) & (v[ok] <= hi[ok])):.1f} % inside the band"


def consistency_figure(arrays: RunArrays, checks: Assessment, *, title: str = "") -> Figure:
    """NEES (estimate - true, normalized by the filter's P) and NIS (innovation normalized
    by S) per step against their two-sided 95 % chi-square bands, log scale."""
    fig = _figure("consistency", arrays)
    ax_nees, ax_nis = _stack(fig, 2)
    s, t = checks.series, arrays.t
    n = len(arrays.state_names)
    ax_nees.plot(t, s["nees"], color=TRUE, lw=0.8, label=f"NEES ({n} dof)")
    _band(ax_nees, t, s, "nees", "NEES = e' P^-1 e, e = estimate - true")
    ok = np.isfinite(s["nis"])
    ax_nis.plot(t[ok], s["nis"][ok], ".", color=EST, ms=1.5, label="NIS (dof: channels fused)")
    _band(ax_nis, t, s, "nis", "NIS = nu' S^-1 nu, nu = z - prediction")
    if title:
        fig.suptitle(title)
    return fig


def _band(ax: Axes, t: np.ndarray, s: dict[str, np.ndarray], key: str, what: str) -> None:
    """The two-sided 95 % band of series `key` (s[key + "_lo"], s[key + "_hi"]) on a log
    axis, titled with its definition and the fraction of steps inside."""
    lo, hi = s[f"{key}_lo"], s[f"{key}_hi"]
    ax.plot(t, lo, color=BAND, lw=1.0, ls="--", label="95 % band")
    ax.plot(t, hi, color=BAND, lw=1.0, ls="--", label="_nolegend_")
    ax.set_yscale("log")
    ax.set_ylabel(f"{key.upper()} [-]")
    ax.set_title(f"{what}: " + _band_fraction(s[key], lo, hi), fontsize="small")
    _legend(ax)


def path_frame_figure(arrays: RunArrays, checks: Assessment, *, title: str = "") -> Figure:
    """Cross-track error, heading relative to the path and along-track lag at the nearest
    point of the reference path (docs/metrics.md), each with its sign convention."""
    fig = _figure("path_frame", arrays)
    rows = (
        ("path_cross_track", "cross-track [m]", "cross-track error, left of the path +"),
        ("path_heading", "heading [rad]", "heading - path heading, counter-clockwise +"),
        ("path_lag", "lag [m]", "along-track lag, behind the reference point +"),
    )
    for ax, (key, ylabel, label) in zip(_stack(fig, 3), rows, strict=True):
        ax.plot(arrays.t, checks.series[key], color=TRUE, lw=1.0, label=label)
        ax.axhline(0.0, color="k", lw=0.5, label="zero")
        ax.set_ylabel(ylabel)
        _legend(ax)
    fig.suptitle(f"{title}: path-frame errors" if title else "path-frame errors")
    return fig


def attenuation_figure(arrays: RunArrays, checks: Assessment, *, title: str = "") -> Figure:
    """The running sides of eq. 7.112 (the promise holds while lhs <= rhs) and the size of
    the disturbance estimate d."""
    fig = _figure("attenuation", arrays)
    ax_run, ax_d = _stack(fig, 2)
    s, t = checks.series, arrays.t
    ax_run.plot(t, s["att_lhs"], color=TRUE, lw=1.2, ls=TRUE_LS, label="2V(t) - 2V(0) + int e'Qe")
    ax_run.plot(t, s["att_rhs"], color=REF, lw=1.5, ls="--", label="rho^2 int |d|^2")
    ax_run.set_yscale("symlog", linthresh=1e-6)
    # Both sides are time integrals of squared errors weighted by Q (and of rho^2 |d|^2).
    ax_run.set_ylabel("error energy\n[Q-weighted unit^2 s]")
    ax_run.set_title(
        "eq. 7.112 holds while the blue line is below the red. Both sides: time integrals of"
        f"\nsquared errors weighted by Q, the errors in {_state_units(arrays)}",
        fontsize="small",
    )
    _legend(ax_run)
    ax_d.plot(t, s["att_d_norm"], color="gray", lw=0.8, label="|d| (L = I)")
    ax_d.set_yscale("log")
    ax_d.set_ylabel("|d| [unit/s]")
    ax_d.set_title(
        "d: the error dynamics the linearized model does not explain, in " + _rate_units(arrays),
        fontsize="small",
    )
    _legend(ax_d)
    if title:
        fig.suptitle(title)
    return fig


def _distinct(units: Sequence[str]) -> list[str]:
    return [u for i, u in enumerate(units) if u != "-" and u not in units[:i]]


def _per_second(u: str) -> str:
    """A state's unit divided by seconds: m -> m/s, rad/s -> rad/s^2."""
    return f"{u[:-2]}/s^2" if u.endswith("/s") else f"{u}/s"


def _state_units(arrays: RunArrays) -> str:
    """The units of the states, each once: "m, rad" (unicycle)."""
    return ", ".join(_distinct([unit(n) for n in arrays.state_names])) or "-"


def _rate_units(arrays: RunArrays) -> str:
    """The units of d, the residual of the error dynamics: each state's unit per second."""
    return ", ".join(_distinct([_per_second(unit(n)) for n in arrays.state_names])) or "-"


def check_figures(arrays: RunArrays, *, title: str = "") -> dict[str, Figure]:
    """The assessment figures the run has data for, by kind (CHECK_KINDS order)."""
    checks = assess(arrays)
    out: dict[str, Figure] = {}
    if "nees" in checks.series:
        out["consistency"] = consistency_figure(arrays, checks, title=title)
    if "path_cross_track" in checks.series:
        out["path_frame"] = path_frame_figure(arrays, checks, title=title)
    if "att_lhs" in checks.series:
        out["attenuation"] = attenuation_figure(arrays, checks, title=title)
    return out


def plot_run(arrays: RunArrays, *, out_dir: Path, stem: str, title: str = "") -> list[Path]:
    """Write <stem>_path.png, <stem>_states.png, <stem>_errors.png, <stem>_inputs.png to
    out_dir, then those of CHECK_KINDS the run has data for (<stem>_consistency.png with
    an estimator, <stem>_path_frame.png, <stem>_attenuation.png with a Riccati controller).

    Returns the paths in that order. out_dir is created when missing.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {
        "path": path_figure(arrays, title=title),
        "states": states_figure(arrays, title=title),
        "errors": errors_figure(arrays, title=title),
        "inputs": inputs_figure(arrays, title=title),
        **check_figures(arrays, title=title),
    }
    paths = []
    for kind in (*KINDS, *CHECK_KINDS):
        if kind not in figures:
            continue
        p = out_dir / f"{stem}_{kind}.png"
        figures[kind].savefig(p, dpi=DPI)
        paths.append(p)
    return paths
