"""PNG figures of one run in the seed's style (Figs. 7.2, 7.6-7.9, 7.31-7.32).

Reference red, true blue, estimate green (dashed). Figures are built on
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

DPI = 100
PATH_SIZE_IN = (6.0, 6.0)  # [in] width, height of the x-y figure
PANEL_WIDTH_IN = 8.0  # [in] width of the time-series figures
ROW_HEIGHT_IN = 1.8  # [in] height per subplot row of the time-series figures
MIN_HEIGHT_IN = 3.0

REF, TRUE, EST = "red", "blue", "green"

KINDS = ("path", "states", "errors", "inputs")


def _has_riccati(arrays: RunArrays) -> bool:
    return bool(np.isfinite(arrays.rho_used).any() or np.isfinite(arrays.solve_us).any())


def _rows(kind: str, arrays: RunArrays) -> int:
    match kind:
        case "states" | "errors":
            return len(arrays.state_names)
        case "inputs":
            return len(arrays.input_names) + (2 if _has_riccati(arrays) else 0)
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
    """The x-y plane: reference (red), true path (blue), estimate (green dashed); Fig. 7.2a."""
    fig = _figure("path", arrays)
    ax = fig.add_subplot()
    ax.plot(arrays.x_ref[:, 0], arrays.x_ref[:, 1], color=REF, lw=1.5, label="reference")
    ax.plot(arrays.x[:, 0], arrays.x[:, 1], color=TRUE, lw=1.2, label="true")
    if arrays.x_hat is not None:
        ax.plot(
            arrays.x_hat[:, 0], arrays.x_hat[:, 1], color=EST, lw=1.0, ls="--", label="estimate"
        )
    ax.plot(arrays.x[:1, 0], arrays.x[:1, 1], "o", color=TRUE, ms=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    if title:
        ax.set_title(title)
    return fig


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
    for i, (ax, name) in enumerate(zip(_stack(fig, n), arrays.state_names, strict=True)):
        ax.plot(t, arrays.x_ref[:, i], color=REF, lw=1.5, label="reference")
        ax.plot(t, true[:, i], color=TRUE, lw=1.0, label="true")
        if est is not None:
            ax.plot(t, est[:, i], color=EST, lw=1.0, ls="--", label="estimate")
        ax.set_ylabel(name)
    fig.axes[0].legend(loc="upper right", fontsize="small", ncol=3)
    if title:
        fig.suptitle(title)
    return fig


def errors_figure(
    arrays: RunArrays, *, title: str = "", angle_states: Sequence[int] | None = None
) -> Figure:
    """Tracking error of each state, angles wrapped; Fig. 7.8."""
    fig = _figure("errors", arrays)
    e = tracking_errors(arrays, angle_states=angle_states)
    n = len(arrays.state_names)
    for i, (ax, name) in enumerate(zip(_stack(fig, n), arrays.state_names, strict=True)):
        ax.plot(arrays.t, e[:, i], color=TRUE, lw=1.0)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"e_{name}")
    if title:
        fig.suptitle(title)
    return fig


def inputs_figure(arrays: RunArrays, *, title: str = "") -> Figure:
    """Applied inputs (blue) and feedforward (red dashed), then rho used and solve time; 7.31b."""
    fig = _figure("inputs", arrays)
    axes = _stack(fig, _rows("inputs", arrays))
    t = arrays.t
    m = len(arrays.input_names)
    for j, name in enumerate(arrays.input_names):
        axes[j].plot(t, arrays.u[:, j], color=TRUE, lw=1.0, label="applied")
        axes[j].plot(t, arrays.u_ref[:, j], color=REF, lw=1.0, ls="--", label="feedforward")
        axes[j].set_ylabel(name)
    axes[0].legend(loc="upper right", fontsize="small", ncol=2)
    if _has_riccati(arrays):
        axes[m].plot(t, arrays.rho_used, color=TRUE, lw=1.0)
        bad = ~np.asarray(arrays.feasible, dtype=bool)
        if bad.any():
            axes[m].plot(t[bad], arrays.rho_used[bad], "x", color=REF, ms=4, label="infeasible")
            axes[m].legend(loc="upper right", fontsize="small")
        axes[m].set_ylabel("rho used")
        axes[m + 1].plot(t, arrays.solve_us, color="gray", lw=0.8)
        axes[m + 1].set_ylabel("solve [us]")
    if title:
        fig.suptitle(title)
    return fig


def plot_run(arrays: RunArrays, *, out_dir: Path, stem: str, title: str = "") -> list[Path]:
    """Write <stem>_path.png, <stem>_states.png, <stem>_errors.png, <stem>_inputs.png to out_dir.

    Returns the four paths in that order. out_dir is created when missing.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {
        "path": path_figure(arrays, title=title),
        "states": states_figure(arrays, title=title),
        "errors": errors_figure(arrays, title=title),
        "inputs": inputs_figure(arrays, title=title),
    }
    paths = []
    for kind in KINDS:
        p = out_dir / f"{stem}_{kind}.png"
        figures[kind].savefig(p, dpi=DPI)
        paths.append(p)
    return paths
