"""Several runs side by side: one table of the same metrics, one PNG of their paths and errors.

`unimoto compare RUN.json RUN.json ...` reads each run's metrics JSON and its arrays
(.npz, named by the JSON's "arrays" entry or beside it). The table
has one row per run: its label, controller, status, the position RMSE
sqrt(rmse_x^2 + rmse_y^2) over the run and late, the settling time (from when on the
position error stays below SETTLE_M; from the arrays), and each metric asked for
(default: rmse and late_rmse), one column per state. The PNG overlays the runs' x-y
paths over their references, and beside them plots each run's position error
|p - p_ref| and the error of its first angle state (the heading) over time. Every
figure comes from the runs' files; nothing is re-simulated. A file that is missing or
is not a run's metrics (or its arrays) is bad input: one ScenarioError line, and
nothing is written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from unimoto.harness.output.arrays import RunArrays, angle_indices, tracking_errors
from unimoto.harness.output.describe import method_name, read_metrics
from unimoto.harness.output.plot import set_path_limits
from unimoto.harness.output.run_files import read_run
from unimoto.harness.output.settings import (
    differing,
    run_settings,
    settings_text,
    short_names,
    value_text,
)
from unimoto.models.errors import ScenarioError

DEFAULT_METRICS = ("rmse", "late_rmse")
KNOWN_METRICS = ("rmse", "late_rmse", "max_abs_error", "estimation_rmse")
DPI = 100
FIGURE_IN = (13.0, 6.5)  # [in] width, height: the path on the left, two error panels right
REF_COLOR = "0.45"
SETTLE_M = 0.01  # [m] the position error a run has settled within
# The differing settings the table shows as columns (and labels name); the rest are
# listed under the table (`settings_note`).
MAX_SETTING_COLUMNS = 4


@dataclass(frozen=True)
class ComparedRun:
    """One run as compare reads it: its label, its metrics and (for the figure) its arrays."""

    label: str
    json_path: Path
    metrics: dict[str, Any]
    arrays: RunArrays | None


def differing_settings(runs: Sequence[ComparedRun]) -> list[str]:
    """The dotted scenario keys in which the runs' settings differ (settings.py)."""
    return differing([run_settings(r.metrics) for r in runs])


def _labels(paths: Sequence[Path], metrics: Sequence[dict[str, Any]]) -> list[str]:
    """Each run's scenario name where the names differ; where they repeat, the settings
    that differ (rho=10, rho=20), led by the name where not all names are the same;
    else folder/stem (the same scenario and settings, e.g. two versions of the code)."""
    names = [str(m.get("scenario") or p.stem) for p, m in zip(paths, metrics, strict=True)]
    if len(set(names)) == len(names):
        return names
    flat = [run_settings(m) for m in metrics]
    keys = differing(flat)
    if keys:
        texts = [settings_text(f, keys[:MAX_SETTING_COLUMNS]) for f in flat]
        if len(set(names)) == 1:
            return texts
        return [f"{n} {t}" for n, t in zip(names, texts, strict=True)]
    return [f"{p.parent.name}/{p.stem}" for p in paths]


def load_runs(
    paths: Sequence[Path], *, with_arrays: bool = True, labels: Sequence[str] | None = None
) -> list[ComparedRun]:
    """Read every run first, so that a bad file stops compare before it writes anything."""
    if not paths:
        raise ScenarioError("compare: name at least one RUN.json")
    metrics = [read_metrics(Path(p)) for p in paths]
    if labels is not None and len(labels) != len(paths):
        raise ScenarioError(f"compare: --labels gives {len(labels)} labels for {len(paths)} runs")
    names = list(labels) if labels is not None else _labels([Path(p) for p in paths], metrics)
    runs = []
    for p, m, label in zip(paths, metrics, names, strict=True):
        arrays = read_run(Path(p), m)[1] if with_arrays else None
        runs.append(ComparedRun(label, Path(p), m, arrays))
    return runs


def _num(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else "-"
    return str(v)


def position_rmse(m: dict[str, Any], key: str = "rmse") -> float | None:
    """sqrt(rmse_x^2 + rmse_y^2): the RMS of the planar distance to the reference."""
    d = m.get(key) or {}
    x, y = d.get("x"), d.get("y")
    if x is None or y is None:
        return None
    return math.hypot(float(x), float(y))


def settle_time(arrays: RunArrays, tol_m: float = SETTLE_M) -> float | None:
    """The first time [s] from which |p - p_ref| < tol_m to the end of the run (0 when it
    always was); None when the last sample is not within it."""
    e = tracking_errors(arrays)
    inside = np.hypot(e[:, 0], e[:, 1]) < tol_m
    if len(inside) == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return float(arrays.t[outside[-1] + 1]) if len(outside) else 0.0


def table_rows(
    runs: Sequence[ComparedRun], metrics: Sequence[str] = DEFAULT_METRICS
) -> list[tuple[str, ...]]:
    """The table as rows of strings, the header first (one column per metric and state)."""
    for key in metrics:
        if key not in KNOWN_METRICS:
            raise ScenarioError(
                f"compare: unknown metric {key!r} (one of {', '.join(KNOWN_METRICS)})"
            )
    states: list[str] = []
    for r in runs:
        for s in r.metrics.get("rmse", {}):
            if s not in states:
                states.append(s)
    short = {"rmse": "", "late_rmse": "late ", "max_abs_error": "max ", "estimation_rmse": "est "}
    keys = differing_settings(runs)[:MAX_SETTING_COLUMNS]
    names = short_names(keys)
    header = (
        ("run", "controller")
        + tuple(names[k] for k in keys)
        + ("status", "rmse xy", "late xy", "settle [s]")
        + tuple(f"{short[k]}{s}" for k in metrics for s in states)
    )
    rows = [header]
    for r in runs:
        m = r.metrics
        flat = run_settings(m)
        cells = [
            r.label,
            method_name(m),
            *(("?" if flat is None else value_text(flat.get(k))) for k in keys),
            str(m.get("status")),
            _num(position_rmse(m)),
            _num(position_rmse(m, "late_rmse")),
            "-" if r.arrays is None else _num(settle_time(r.arrays)),
        ]
        for k in metrics:
            d = m.get(k) or {}
            cells += [_num(d.get(s)) for s in states]
        rows.append(tuple(cells))
    return rows


def settings_note(runs: Sequence[ComparedRun]) -> str:
    """A line on the settings that differ beyond the table's columns, and on runs whose
    JSON recorded none ('' when there is nothing to say)."""
    keys = differing_settings(runs)
    parts = []
    if len(keys) > MAX_SETTING_COLUMNS:
        rest = keys[MAX_SETTING_COLUMNS:]
        parts.append(f"{len(rest)} more settings differ: {', '.join(rest)}")
    unknown = [r.label for r in runs if run_settings(r.metrics) is None]
    if unknown and len(unknown) < len(runs):
        parts.append(f"settings not recorded (an older run): {', '.join(unknown)}")
    return "; ".join(parts)


def format_table(rows: Sequence[tuple[str, ...]], *, markdown: bool = False) -> str:
    """Aligned plain text, or a Markdown table (for docs)."""
    if markdown:
        head, *body = rows
        lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in body]
        return "\n".join(lines)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return "\n".join(
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows
    )


def _same_reference(a: RunArrays, b: RunArrays) -> bool:
    return a.x_ref.shape == b.x_ref.shape and bool(
        np.allclose(a.x_ref[:, :2], b.x_ref[:, :2], atol=1e-9)
    )


def compare_figure(runs: Sequence[ComparedRun], *, title: str = "") -> Figure:
    """Paths (left) over their references (grey), position error and heading error (right)."""
    fig = Figure(figsize=FIGURE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.25))
    ax_path = fig.add_subplot(grid[:, 0])
    ax_pos = fig.add_subplot(grid[0, 1])
    ax_ang = fig.add_subplot(grid[1, 1], sharex=ax_pos)
    drawn: list[RunArrays] = []
    angle_name = ""
    for i, r in enumerate(runs):
        a = r.arrays
        if a is None or len(a.t) == 0:
            continue
        color = f"C{i % 10}"
        if not any(_same_reference(a, d) for d in drawn):
            ax_path.plot(
                a.x_ref[:, 0],
                a.x_ref[:, 1],
                color=REF_COLOR,
                lw=2.5,
                alpha=0.6,
                label="reference" if not drawn else None,
            )
            drawn.append(a)
        ax_path.plot(a.x[:, 0], a.x[:, 1], color=color, lw=1.1, label=r.label)
        ax_path.plot(a.x[:1, 0], a.x[:1, 1], "o", color=color, ms=4)
        e = tracking_errors(a)
        ax_pos.plot(a.t, np.hypot(e[:, 0], e[:, 1]), color=color, lw=1.0, label=r.label)
        idx = angle_indices(a)
        if idx:
            ax_ang.plot(a.t, e[:, idx[0]], color=color, lw=1.0)
            angle_name = angle_name or a.state_names[idx[0]]
    ax_path.set_xlabel("x [m]")
    ax_path.set_ylabel("y [m]")
    set_path_limits(ax_path, [d.x_ref for d in drawn] + [r.arrays.x for r in runs if r.arrays])
    ax_path.legend(
        loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=3, fontsize="small", borderaxespad=0
    )
    ax_pos.set_ylabel("|p - p_ref| [m]")
    ax_pos.set_yscale("log")
    ax_ang.set_ylabel(f"e_{angle_name} [rad]" if angle_name else "angle error [rad]")
    ax_ang.axhline(0.0, color="k", lw=0.5)
    ax_ang.set_xlabel("t [s]")
    for ax in (ax_path, ax_pos, ax_ang):
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


FIGURE_NAME = "compare.png"


def figure_path(png: str | Path | None, default_dir: Path) -> Path:
    """Where compare writes its figure: `png` itself, or FIGURE_NAME in it when it names
    a folder (an existing one, or a path ending in a separator); FIGURE_NAME in
    `default_dir` when None. This is the path compare reports, never a temporary one."""
    if png is None:
        return Path(default_dir) / FIGURE_NAME
    text = str(png)
    if Path(text).is_dir() or text.endswith(("/", "\\")):
        return Path(text) / FIGURE_NAME
    return Path(text)


def compare(
    paths: Sequence[Path],
    *,
    png: Path | None,
    metrics: Sequence[str] = DEFAULT_METRICS,
    labels: Sequence[str] | None = None,
    markdown: bool = False,
    title: str = "",
) -> str:
    """The table as text; writes the figure to `png` (None: no figure)."""
    runs = load_runs(paths, labels=labels)
    text = format_table(table_rows(runs, metrics), markdown=markdown)
    note = settings_note(runs)
    if note:
        text += "\n" + note
    if png is not None:
        from unimoto.harness.output.atomic import write_atomic

        fig = compare_figure(runs, title=title)
        png.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(png, lambda tmp: fig.savefig(tmp, dpi=DPI, format="png"))
    return text
