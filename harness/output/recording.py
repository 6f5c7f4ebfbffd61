"""Write one run to a Rerun recording (.rrd), in batches, with a default blueprint.

Entity layout (timeline ``sim_time``, a duration in seconds):

  /world                            3D scene, z up (static ViewCoordinates)
  /world/ground                     ground quad under the paths, when the plant has no floor geom
  /world/static/<geom>              world geoms (GeomVisual.body == -1)
  /world/bodies/<body>              body pose over time (Transform3D column)
  /world/bodies/<body>/<geom>       static geom: its local pose (Transform3D) and shape
  /world/vehicle                    pose marker from (x, y, heading) when the plant has no bodies
  /world/paths/reference            the full reference path (static LineStrips3D, red)
  /top/xy                           top-down view frame (static Transform3D, y flipped so y is up)
  /top/xy/{reference,true,estimate} Points2D columns (red, blue, green), full history in the view
  /top/xy/vehicle                   current position (Points2D column, latest only in the view)
  /states/<name>/{true,reference,estimate}   Scalars
  /errors/<name>                    Scalars, x - x_ref, angles wrapped
  /inputs/<name>/{applied,reference}         Scalars (applied u, feedforward u_ref)
  /velocity/{x_dot,y_dot}/{true,estimate}    Scalars [m/s]
  /riccati/{rho_used,feasible,solve_us}      Scalars (feasible as 0 / 1)
  /plugins/<role>/<name>            Scalars: a plugin's diagnostics (controller, estimator)
  /consistency/{nees,nis}/{value,band_lo,band_hi}   Scalars: NEES, NIS and their 95 % band
  /path/{cross_track,heading,lag}   Scalars: path-frame errors (docs/metrics.md)
  /attenuation/{lhs,rhs}            Scalars: the running sides of eq. 7.112
  /docs/scenario, /docs/metrics, /docs/provenance   TextDocuments (resolved YAML, metrics
                                    JSON, the fingerprint of versions and scenario)

Every time series goes out with one ``send_columns`` call; nothing is logged per step.
Rows whose value is not finite (nan before a solve, a run that blew up) are left out.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from unimoto.harness.output.arrays import (
    GeomVisual,
    RunArrays,
    on_reference_branch,
    tracking_errors,
)
from unimoto.harness.output.recording_file import STALL_S, write_whole
from unimoto.harness.output.rerun_sdk import rr, rrb
from unimoto.models.base import FloatArray

TIMELINE = "sim_time"
# [s] the longest the final flush of a recording may take before it counts as failed.
FLUSH_TIMEOUT_S = 120.0

# Colours of the seed's figures (7.31-7.32): reference red, true blue, estimate green.
RED = (220, 40, 40, 255)
BLUE = (40, 80, 220, 255)
GREEN = (30, 170, 60, 255)
GREY = (150, 150, 150, 255)
# The current position in the x-y view: bright on the viewer's dark background.
MARKER = (255, 200, 40, 255)
FORCE_RGB = (255, 120, 0, 255)  # the arrows of injected forces (pushes, gusts)

_GROUND_RGBA = (0.55, 0.6, 0.55, 1.0)
_NAME_OK = re.compile(r"[^A-Za-z0-9_\-]")


def entity_name(name: str, fallback: str) -> str:
    """A Rerun entity path part for a MuJoCo name (other characters -> '_'; empty -> fallback)."""
    s = _NAME_OK.sub("_", name.strip())
    return s or fallback


def _unique(names: list[str]) -> list[str]:
    """Entity paths made unique by a suffix (_2, _3, ...) where a name repeats."""
    seen: dict[str, int] = {}
    out = []
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}_{seen[n]}")
    return out


def _json_default(obj: Any) -> Any:
    """numpy scalars and arrays in the metrics dict -> plain Python."""
    if isinstance(obj, np.generic | np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def quat_wxyz_to_xyzw(q: FloatArray) -> FloatArray:
    """Reorder quaternions (..., 4) from MuJoCo's (w, x, y, z) to Rerun's (x, y, z, w)."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def _shape(g: GeomVisual, *, bounds: tuple[float, float, float, float]) -> Any:
    """The Rerun archetype of one MuJoCo geom, centred on the geom frame (MuJoCo's conventions).

    MuJoCo sizes: sphere (r), capsule / cylinder (r, half-length along z), ellipsoid and box
    (half-sizes), plane (half-sizes x, y; 0 = infinite: drawn over `bounds`, the paths'
    (xmin, xmax, ymin, ymax), taking the plane's frame as the world's, as for a floor).
    """
    size = np.asarray(g.size, dtype=np.float64)
    rgba = np.asarray(g.rgba, dtype=np.float32)
    solid = rr.components.FillMode.Solid
    match g.kind:
        case "sphere":
            r = float(size[0])
            return rr.Ellipsoids3D(half_sizes=[[r, r, r]], colors=[rgba], fill_mode=solid)
        case "ellipsoid":
            return rr.Ellipsoids3D(half_sizes=[size[:3]], colors=[rgba], fill_mode=solid)
        case "box":
            return rr.Boxes3D(half_sizes=[size[:3]], colors=[rgba], fill_mode=solid)
        case "cylinder":
            return rr.Cylinders3D(
                lengths=[2.0 * size[1]], radii=[size[0]], colors=[rgba], fill_mode=solid
            )
        case "capsule":
            # Rerun's capsule starts at its origin and runs +z; MuJoCo's is centred.
            hl = float(size[1])
            return rr.Capsules3D(
                lengths=[2.0 * hl],
                radii=[size[0]],
                translations=[[0.0, 0.0, -hl]],
                colors=[rgba],
                fill_mode=solid,
            )
        case "mesh":
            if g.vertices is None or g.faces is None:
                raise ValueError(f"geom {g.name!r}: mesh without vertices/faces")
            return rr.Mesh3D(
                vertex_positions=np.asarray(g.vertices, dtype=np.float32),
                triangle_indices=np.asarray(g.faces, dtype=np.uint32),
                albedo_factor=rgba,
            )
        case "plane":
            if size[0] > 0 and size[1] > 0:
                return _quad(float(size[0]), float(size[1]), rgba)
            xmin, xmax, ymin, ymax = bounds
            centre = ((xmin + xmax) / 2 - float(g.pos[0]), (ymin + ymax) / 2 - float(g.pos[1]))
            return _quad((xmax - xmin) / 2, (ymax - ymin) / 2, rgba, centre=centre)
        case _:
            raise ValueError(f"geom {g.name!r}: unknown geom kind {g.kind!r}")


def _quad(
    hx: float,
    hy: float,
    rgba: Sequence[float] | np.ndarray,
    *,
    centre: tuple[float, float] = (0.0, 0.0),
) -> rr.Mesh3D:
    """A flat rectangle of half-sizes (hx, hy) [m] around `centre` in z = 0, two triangles."""
    cx, cy = centre
    corners = [[cx - hx, cy - hy], [cx + hx, cy - hy], [cx + hx, cy + hy], [cx - hx, cy + hy]]
    v = np.column_stack([np.asarray(corners), np.zeros(4)]).astype(np.float32)
    f = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
    n = np.tile(np.array([0.0, 0.0, 1.0], dtype=np.float32), (4, 1))
    return rr.Mesh3D(
        vertex_positions=v,
        triangle_indices=f,
        vertex_normals=n,
        albedo_factor=np.asarray(rgba, dtype=np.float32),
    )


def _path_bounds(arrays: RunArrays) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) [m] of the reference and true paths, 10 % margin (min 0.5 m)."""
    pts = np.concatenate([arrays.x_ref[:, :2], arrays.x[:, :2]])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return -1.0, 1.0, -1.0, 1.0
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = np.maximum(0.1 * (hi - lo), 0.5)
    lo, hi = lo - pad, hi + pad
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _times(t: FloatArray) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=np.float64))


def _send_scalars(
    rec: rr.RecordingStream,
    path: str,
    t: FloatArray,
    values: FloatArray,
    *,
    color: Sequence[int],
    name: str,
) -> None:
    """One Scalars series (finite rows only) and its static line style."""
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v)
    if not ok.any():
        return
    # Min-max aggregation: a zoomed-out plot keeps the true peaks (the default averages
    # the samples under a pixel and halves short spikes such as rho's at a start-up).
    rec.log(
        path,
        rr.SeriesLines(colors=[color], names=[name], aggregation_policy="minmax"),
        static=True,
    )
    rec.send_columns(path, indexes=[_times(t[ok])], columns=rr.Scalars.columns(scalars=v[ok]))


def _send_points2d(
    rec: rr.RecordingStream,
    path: str,
    t: FloatArray,
    xy: FloatArray,
    *,
    color: Sequence[int],
    radius: float,
    order: float,
) -> None:
    """One Points2D column (one point per time), rows that float32 holds only (a diverged
    estimate can run past it); style and draw order (higher on top) logged statically."""
    ok = np.all(np.abs(xy) < np.finfo(np.float32).max, axis=1)  # also drops NaN and inf
    if not ok.any():
        return
    # Negative radii are UI points: the same size on screen at any zoom.
    rec.log(
        path,
        rr.Points2D.from_fields(colors=[color], radii=[-radius], draw_order=order),
        static=True,
    )
    rec.send_columns(path, indexes=[_times(t[ok])], columns=rr.Points2D.columns(positions=xy[ok]))


def _log_scene(rec: rr.RecordingStream, arrays: RunArrays) -> None:
    """Static geometry, the ground, body poses over time (or a vehicle marker), the 3D reference."""
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    bounds = _path_bounds(arrays)
    if not any(g.kind == "plane" for g in arrays.geoms):  # the model plant has no floor
        xmin, xmax, ymin, ymax = bounds
        rec.log("/world/ground", rr.Transform3D(translation=[0.0, 0.0, -0.001]), static=True)
        rec.log(
            "/world/ground",
            _quad(
                (xmax - xmin) / 2,
                (ymax - ymin) / 2,
                _GROUND_RGBA,
                centre=((xmin + xmax) / 2, (ymin + ymax) / 2),
            ),
            static=True,
        )

    bodies = _body_entities(arrays)
    paths = _unique(
        [
            ("/world/static" if g.body < 0 else f"/world/bodies/{bodies[g.body]}")
            + f"/{entity_name(g.name, f'geom{i}')}"
            for i, g in enumerate(arrays.geoms)
        ]
    )
    for g, path in zip(arrays.geoms, paths, strict=True):
        rec.log(
            path,
            rr.Transform3D(
                translation=np.asarray(g.pos, dtype=np.float64),
                quaternion=rr.Quaternion(xyzw=quat_wxyz_to_xyzw(g.quat)),
            ),
            static=True,
        )
        rec.log(path, _shape(g, bounds=bounds), static=True)

    t = arrays.t
    if arrays.body_pos is not None and arrays.body_quat is not None:
        for b, name in enumerate(bodies):
            pos = arrays.body_pos[:, b, :]
            quat = quat_wxyz_to_xyzw(arrays.body_quat[:, b, :])
            ok = np.all(np.isfinite(pos), axis=1) & np.all(np.isfinite(quat), axis=1)
            if not ok.any():
                continue
            rec.send_columns(
                f"/world/bodies/{name}",
                indexes=[_times(t[ok])],
                columns=rr.Transform3D.columns(translation=pos[ok], quaternion=quat[ok]),
            )
    else:
        _log_vehicle_marker(rec, arrays)

    ref = arrays.x_ref[:, :2]
    ref = ref[np.all(np.isfinite(ref), axis=1)]
    if len(ref) > 1:
        strip = np.column_stack([ref, np.full(len(ref), 0.002)])
        rec.log(
            "/world/paths/reference",
            rr.LineStrips3D([strip], colors=[RED], radii=[-1.5]),
            static=True,
        )


def _body_entities(arrays: RunArrays) -> list[str]:
    """Entity names of the plant's bodies, as under /world/bodies (unique, Rerun-safe)."""
    return _unique([entity_name(b, f"body{i}") for i, b in enumerate(arrays.body_names)])


def _heading_index(arrays: RunArrays) -> int | None:
    """Index of the heading state, or None: the models list it first among their angle states
    (unicycle theta; motorcycle psi, then phi and delta)."""
    return arrays.angle_states[0] if arrays.angle_states else None


def _log_vehicle_marker(rec: rr.RecordingStream, arrays: RunArrays) -> None:
    """A box at (x, y) turned by the heading state, for plants without bodies (the model plant)."""
    heading = _heading_index(arrays)
    x = arrays.x
    yaw = x[:, heading] if heading is not None else np.zeros(len(x))
    ok = np.all(np.isfinite(x[:, :2]), axis=1) & np.isfinite(yaw)
    if not ok.any():
        return
    half = yaw[ok] / 2.0
    quat = np.column_stack([np.zeros((ok.sum(), 2)), np.sin(half), np.cos(half)])  # xyzw about z
    pos = np.column_stack([x[ok, 0], x[ok, 1], np.full(ok.sum(), 0.1)])
    rec.log(
        "/world/vehicle",
        rr.Boxes3D(half_sizes=[[0.25, 0.15, 0.1]], colors=[BLUE], fill_mode="solid"),
        static=True,
    )
    rec.send_columns(
        "/world/vehicle",
        indexes=[_times(arrays.t[ok])],
        columns=rr.Transform3D.columns(translation=pos, quaternion=quat),
    )


def _log_forces(rec: rr.RecordingStream, arrays: RunArrays, perturbations: Any) -> None:
    """Each push and gust of the metrics' `perturbations` as an arrow at its body's centre
    while it acts (world frame; 1 m long for the run's largest force; a sine or random
    gust at its amplitude, whose value over time is the .npz's d_wrench), cleared when it
    ends: /world/forces/p<i>, i its index in the list."""
    if arrays.d_wrench is None or arrays.body_pos is None or not isinstance(perturbations, list):
        return
    names, t = list(arrays.body_names), arrays.t
    if len(t) < 2:
        return
    dt = float(t[1] - t[0])
    acting = []
    for i, p in enumerate(perturbations):
        if not isinstance(p, dict) or p.get("kind") not in ("push", "gust"):
            continue
        if p.get("body") not in names:
            continue
        start, duration = float(p.get("start", 0.0)), p.get("duration")
        if p["kind"] == "push" and duration:
            force = np.asarray(p["impulse"], dtype=np.float64) / float(duration)
        else:
            force = np.asarray(p["force"], dtype=np.float64)  # a sine or random gust: its amplitude
        stop = start + float(duration) if duration is not None else float(t[-1]) + dt
        k = np.flatnonzero((t >= start - 1e-9) & (t < stop - 1e-9))
        if len(k) and np.any(force != 0.0):
            acting.append((i, names.index(p["body"]), force, k, stop))
    if not acting:
        return
    scale = 1.0 / max(float(np.linalg.norm(f)) for _, _, f, _, _ in acting)
    for i, b, force, k, stop in acting:
        path = f"/world/forces/p{i}"
        rec.send_columns(
            path,
            indexes=[_times(t[k])],
            columns=rr.Arrows3D.columns(
                origins=arrays.body_pos[k, b, :],
                vectors=np.tile(force * scale, (len(k), 1)),
                colors=np.tile(np.array(FORCE_RGB, dtype=np.uint8), (len(k), 1)),
            ),
        )
        rec.set_time(TIMELINE, duration=stop)
        rec.log(path, rr.Clear(recursive=False))


def _log_top(rec: rr.RecordingStream, arrays: RunArrays) -> None:
    """The top-down x-y view: reference, true and estimated paths, and the current position."""
    # A 2D view has y pointing down; flip it once here so the data keep their own (x, y).
    rec.log("/top/xy", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    t = arrays.t
    # Millimetres apart at any useful zoom: the reference is drawn widest and first, so that
    # it shows as a red rim around the true path, and the estimate thinnest, on top.
    _send_points2d(
        rec, "/top/xy/reference", t, arrays.x_ref[:, :2], color=RED, radius=3.0, order=1.0
    )
    _send_points2d(rec, "/top/xy/true", t, arrays.x[:, :2], color=BLUE, radius=1.75, order=2.0)
    if arrays.x_hat is not None:
        _send_points2d(
            rec, "/top/xy/estimate", t, arrays.x_hat[:, :2], color=GREEN, radius=1.0, order=3.0
        )
    _send_points2d(rec, "/top/xy/vehicle", t, arrays.x[:, :2], color=MARKER, radius=6.0, order=4.0)


def _log_series(
    rec: rr.RecordingStream, arrays: RunArrays, *, angle_states: Sequence[int] | None
) -> None:
    """States, errors, inputs, velocities and Riccati figures as Scalars columns."""
    t = arrays.t
    true = on_reference_branch(arrays, arrays.x, angle_states=angle_states)
    est = None
    if arrays.x_hat is not None:
        est = on_reference_branch(arrays, arrays.x_hat, angle_states=angle_states)
    for i, name in enumerate(arrays.state_names):
        base = f"/states/{name}"
        _send_scalars(rec, f"{base}/true", t, true[:, i], color=BLUE, name=f"{name} true")
        _send_scalars(
            rec, f"{base}/reference", t, arrays.x_ref[:, i], color=RED, name=f"{name} reference"
        )
        if est is not None:
            _send_scalars(
                rec, f"{base}/estimate", t, est[:, i], color=GREEN, name=f"{name} estimate"
            )
    e = tracking_errors(arrays, angle_states=angle_states)
    for i, name in enumerate(arrays.state_names):
        _send_scalars(rec, f"/errors/{name}", t, e[:, i], color=BLUE, name=f"{name} error")
    for j, name in enumerate(arrays.input_names):
        base = f"/inputs/{name}"
        _send_scalars(rec, f"{base}/applied", t, arrays.u[:, j], color=BLUE, name=f"{name} applied")
        _send_scalars(
            rec, f"{base}/reference", t, arrays.u_ref[:, j], color=RED, name=f"{name} feedforward"
        )
    for k, name in enumerate(("x_dot", "y_dot")):
        base = f"/velocity/{name}"
        _send_scalars(rec, f"{base}/true", t, arrays.vel[:, k], color=BLUE, name=f"{name} true")
        if arrays.vel_hat is not None:
            _send_scalars(
                rec,
                f"{base}/estimate",
                t,
                arrays.vel_hat[:, k],
                color=GREEN,
                name=f"{name} estimate",
            )
    _send_scalars(rec, "/riccati/rho_used", t, arrays.rho_used, color=BLUE, name="rho used")
    _send_scalars(
        rec,
        "/riccati/feasible",
        t,
        np.asarray(arrays.feasible, dtype=np.float64),
        color=GREEN,
        name="feasible",
    )
    _send_scalars(rec, "/riccati/solve_us", t, arrays.solve_us, color=GREY, name="solve [us]")
    for key, series in arrays.diagnostics.items():
        path = f"/plugins/{key.replace('.', '/', 1)}"
        _send_scalars(rec, path, t, series, color=BLUE, name=key.partition(".")[2])


# Assessment series (harness/output/assessment.py) -> (entity, colour, legend name).
_CHECK_SERIES = {
    "nees": ("/consistency/nees/value", BLUE, "NEES"),
    "nees_lo": ("/consistency/nees/band_lo", GREY, "95 % band low"),
    "nees_hi": ("/consistency/nees/band_hi", GREY, "95 % band high"),
    "nis": ("/consistency/nis/value", GREEN, "NIS"),
    "nis_lo": ("/consistency/nis/band_lo", GREY, "95 % band low"),
    "nis_hi": ("/consistency/nis/band_hi", GREY, "95 % band high"),
    "path_cross_track": ("/path/cross_track", BLUE, "cross-track [m], left +"),
    "path_heading": ("/path/heading", BLUE, "heading - path [rad], ccw +"),
    "path_lag": ("/path/lag", BLUE, "along-track lag [m], behind +"),
    "att_lhs": ("/attenuation/lhs", BLUE, "2V(t) - 2V(0) + int e'Qe"),
    "att_rhs": ("/attenuation/rhs", RED, "rho^2 int |d|^2"),
}


def _log_checks(rec: rr.RecordingStream, t: FloatArray, series: dict[str, FloatArray]) -> None:
    """The assessment's series (those of _CHECK_SERIES that the run has)."""
    for key, (path, color, name) in _CHECK_SERIES.items():
        if key in series and len(series[key]) == len(t):
            _send_scalars(rec, path, t, series[key], color=color, name=name)


def _check_panels(series: dict[str, FloatArray]) -> list[tuple[str, list[str]]]:
    """(tab name, view origins) of the assessment's tabs the run has series for."""
    out = [("path frame", ["/path/cross_track", "/path/heading", "/path/lag"])]
    if "nees" in series:
        out.append(("consistency", ["/consistency/nees", "/consistency/nis"]))
    if "att_lhs" in series:
        out.append(("attenuation", ["/attenuation"]))
    return out if "path_cross_track" in series else out[1:]


def build_blueprint(
    arrays: RunArrays, series: dict[str, FloatArray] | None = None
) -> rrb.Blueprint:
    """Default layout: 3D scene and top-down paths on the left, the figures' panels on the right."""
    full = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.infinite(),
        end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
    )
    now = rrb.VisibleTimeRange(
        TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
        end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
    )
    xmin, xmax, ymin, ymax = _path_bounds(arrays)
    top = rrb.Spatial2DView(
        origin="/top",
        name="x-y path",
        time_ranges=full,
        # The view shows /top/xy flipped (y up): its bounds are in flipped coordinates.
        visual_bounds=rrb.VisualBounds2D(x_range=[xmin, xmax], y_range=[-ymax, -ymin]),
        overrides={"/top/xy/vehicle": rrb.VisibleTimeRanges(now)},
    )
    scene = rrb.Spatial3DView(
        origin="/world",
        name="3D",
        line_grid=rrb.LineGrid3D(visible=True),
        eye_controls=_eye(arrays),
    )

    def panel(name: str, origins: Sequence[str]) -> rrb.Container:
        # Legends top right: the start-up transient, at the left, stays in sight.
        views = [
            rrb.TimeSeriesView(
                origin=o, name=o.rsplit("/", 1)[-1], plot_legend=rrb.PlotLegend(corner="righttop")
            )
            for o in origins
        ]
        return rrb.Vertical(*views, name=name)

    # Both models start with the planar pose (x, y, heading); a longer state (the
    # motorcycle's 7) gets its other states in tabs of their own, so no plot is squeezed
    # to a sliver.
    names = arrays.state_names
    groups = [names[:3], names[3:]] if len(names) > 4 else [names]
    tabs = [
        panel(
            kind if len(groups) == 1 else f"{kind} {k + 1}/{len(groups)}",
            [f"/{kind}/{n}" for n in group],
        )
        for kind in ("states", "errors")
        for k, group in enumerate(groups)
    ]
    tabs += [
        panel("inputs", [f"/inputs/{n}" for n in arrays.input_names]),
        panel("velocity", ["/velocity/x_dot", "/velocity/y_dot"]),
        panel("riccati", ["/riccati/rho_used", "/riccati/feasible", "/riccati/solve_us"]),
    ]
    if arrays.diagnostics:  # a plugin's own series, "role.name" -> /plugins/role/name
        tabs.append(
            panel("plugins", [f"/plugins/{k.replace('.', '/', 1)}" for k in arrays.diagnostics])
        )
    tabs += [panel(name, origins) for name, origins in _check_panels(series or {})]
    tabs += [
        rrb.Horizontal(
            rrb.TextDocumentView(origin="/docs/scenario", name="scenario"),
            rrb.TextDocumentView(origin="/docs/metrics", name="metrics"),
            rrb.TextDocumentView(origin="/docs/provenance", name="provenance"),
            name="docs",
        ),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(scene, top, row_shares=[1, 1]),
            rrb.Tabs(*tabs),
            column_shares=[1, 1],
        ),
        # Opened at the end of the run (the whole path drawn), not playing from t = 0;
        # the side panels and the streams list folded away to give the views the room.
        rrb.TimePanel(state="collapsed", play_state="following"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def _eye(arrays: RunArrays) -> rrb.EyeControls3D | None:
    """The 3D camera: behind, to the right of and above the vehicle where the run ends,
    looking at it and following it over time. None when there is no finite position."""
    x = arrays.x
    ok = np.all(np.isfinite(x[:, :2]), axis=1)
    if not ok.any():
        return None
    k = int(np.flatnonzero(ok)[-1])
    heading = _heading_index(arrays)
    h = float(x[k, heading]) if heading is not None and np.isfinite(x[k, heading]) else 0.0
    size = 0.5  # [m] the model plant's marker box
    entity = "/world/vehicle"
    if arrays.body_pos is not None and len(arrays.body_names):
        entity = f"/world/bodies/{_body_entities(arrays)[0]}"
        spread = np.linalg.norm(arrays.body_pos[k] - arrays.body_pos[k, 0], axis=1)
        if np.all(np.isfinite(spread)):
            size = max(size, float(spread.max()) + 0.3)
    back = -np.array([np.cos(h), np.sin(h)])
    right = np.array([np.sin(h), -np.cos(h)])
    eye = x[k, :2] + size * (3.0 * back + 2.0 * right)
    return rrb.EyeControls3D(
        position=[float(eye[0]), float(eye[1]), 2.0 * size],
        look_target=[float(x[k, 0]), float(x[k, 1]), 0.3 * size],
        tracking_entity=entity,
    )


def _write(
    tmp: Path,
    arrays: RunArrays,
    *,
    scenario_yaml: str,
    metrics: dict[str, Any],
    application_id: str,
    angle_states: Sequence[int] | None,
    series: dict[str, FloatArray],
) -> None:
    """Everything of one recording into the file `tmp`, footer included."""
    rec = rr.RecordingStream(application_id)
    try:
        rec.save(tmp, default_blueprint=build_blueprint(arrays, series))
        _log_scene(rec, arrays)
        _log_forces(rec, arrays, metrics.get("perturbations"))
        _log_top(rec, arrays)
        _log_series(rec, arrays, angle_states=angle_states)
        _log_checks(rec, arrays.t, series)
        rec.log(
            "/docs/scenario",
            rr.TextDocument(scenario_yaml, media_type=rr.MediaType.TEXT),
            static=True,
        )
        rec.log(
            "/docs/metrics",
            rr.TextDocument(
                json.dumps(metrics, indent=2, default=_json_default), media_type=rr.MediaType.TEXT
            ),
            static=True,
        )
        if "provenance" in metrics:
            rec.log(
                "/docs/provenance",
                rr.TextDocument(
                    json.dumps(metrics["provenance"], indent=2, default=_json_default),
                    media_type=rr.MediaType.TEXT,
                ),
                static=True,
            )
        # Bounded (the SDK's default is 1e38 s); recording_file.py bounds the rest.
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
    finally:
        rec.disconnect()  # writes the footer (or closes the stream on an error)


def write_recording(
    path: Path,
    arrays: RunArrays,
    *,
    scenario_yaml: str,
    metrics: dict[str, Any],
    application_id: str = "unimoto",
    angle_states: Sequence[int] | None = None,
    series: dict[str, FloatArray] | None = None,
    stall_s: float = STALL_S,
) -> float:
    """Write the run to `path` (.rrd) and return the seconds it took.

    The file is written under a temporary name in the same directory
    (``.<name>.<pid>-<random>.part``) and renamed when complete, footer included, so
    `path` never holds a half-written file. A write that fails, makes no progress for
    `stall_s` seconds, or ends without a footer raises RecordingError (one line: the
    file and the cause; harness/output/recording_file.py); the temporary file is
    removed and a file already at `path` stays untouched.

    angle_states: indices of the angle states (wrapped in /errors); None takes them by name.
    series: the assessment's per-step series (harness/output/assessment.py), (N,) each.
    """
    t0 = time.perf_counter()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_whole(
        path,
        lambda tmp: _write(
            tmp,
            arrays,
            scenario_yaml=scenario_yaml,
            metrics=metrics,
            application_id=application_id,
            angle_states=angle_states,
            series=series or {},
        ),
        stall_s=stall_s,
    )
    return time.perf_counter() - t0
