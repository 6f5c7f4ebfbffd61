"""Path-frame errors: cross-track, heading relative to the path, along-track lag.

The reference path is the polyline of the reference positions p_j (M x 2) sampled at
the control steps, with its arc length s_j (the distance travelled along it, which
keeps growing through a reversal) and the reference heading h_j (the way the
reference vehicle faces: the tangent's direction when driving forward, the tangent
turned by pi when reversing). For a position p at step k:

  nearest point:  p* = a + tau (b - a) on the segment [a, b] = [p_j, p_j+1] closest to p,
                  searched only among the segments j in [k - W, k + W) around the
                  time-indexed reference sample k (W samples = `window_s` seconds);
  cross-track:    e_ct = n* . (p - p*),  n* = (-sin h*, cos h*): positive to the LEFT of
                  the reference vehicle's facing direction  [m]
  heading error:  e_h = wrap(heading - h*), h* = h_j + tau wrap(h_j+1 - h_j)  [rad]
  along-track lag: e_lag = s_k - s*,  s* = s_j + tau (s_j+1 - s_j): positive when the
                  vehicle is BEHIND the time-indexed reference point  [m]

The window is the rule for paths that cross themselves (the eight: the other lobe is
seconds of path away, outside the window) and for reversals (parking: the leg after a
cusp lies next to the leg before it, but only the part within the window competes).
Among equally near points (a stop: zero-length segments) the one nearest in index to
k is taken. A nearest point on the first or last segment of a window that does not
end at the path's end is flagged `at_edge`: the vehicle is more than `window_s` of
path away from its reference point and the figures there are not trustworthy.
The polyline replaces the path by chords: on curvature kappa with sample spacing ds
the cross-track error is off by at most kappa ds^2 / 8 (6e-6 m at 1 cm on R = 2 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from unimoto.models.base import FloatArray, wrap_angle

DEFAULT_WINDOW_S = 2.0  # half-width of the nearest-point search [s of reference]
_CHUNK = 256  # rows per vectorized block (memory: _CHUNK x 2W candidate segments)


@dataclass(frozen=True)
class PathFrameErrors:
    """Per-sample path-frame errors (each (N,)); see the module docstring for signs.

    cross_track [m], heading [rad], lag [m], s_nearest [m]: arc length of the nearest
    point; at_edge: bool, the nearest point lies on the search window's edge.
    """

    cross_track: FloatArray
    heading: FloatArray
    lag: FloatArray
    s_nearest: FloatArray
    at_edge: np.ndarray


def arc_length(path: FloatArray) -> FloatArray:
    """s (M,): cumulative length of the polyline path (M x 2), s[0] = 0 [m]."""
    seg = np.hypot(*np.diff(np.asarray(path, dtype=np.float64), axis=0).T)
    return np.concatenate(([0.0], np.cumsum(seg)))


def window_samples(window_s: float, dt: float) -> int:
    """W: the search half-width in samples for a window of window_s seconds at step dt."""
    return max(1, int(np.ceil(window_s / dt - 1e-9)))


def path_frame_errors(
    pos: FloatArray,
    heading: FloatArray,
    path: FloatArray,
    path_heading: FloatArray,
    *,
    window: int,
    ref_index: np.ndarray | None = None,
) -> PathFrameErrors:
    """Path-frame errors of positions pos (N x 2) and headings heading (N,) [rad]
    against the polyline path (M x 2) with reference headings path_heading (M,).

    window: W, the search half-width in samples. ref_index (N,): the time-indexed
    reference sample of each step (default: k itself, the path sampled at the same
    times as pos). Non-finite rows give nan.
    """
    pos = np.asarray(pos, dtype=np.float64)
    path = np.asarray(path, dtype=np.float64)
    hp = np.asarray(path_heading, dtype=np.float64)
    N, M = len(pos), len(path)
    kk = np.arange(N) if ref_index is None else np.asarray(ref_index, dtype=np.intp)
    s = arc_length(path)
    nan = np.full(N, np.nan)
    ct, he, lag, sn = nan.copy(), nan.copy(), nan.copy(), nan.copy()
    edge = np.zeros(N, dtype=bool)
    if M < 2:
        return PathFrameErrors(ct, he, lag, sn, edge)
    ab_all = np.diff(path, axis=0)
    len2_all = np.einsum("ij,ij->i", ab_all, ab_all)
    ok = np.all(np.isfinite(pos), axis=1) & np.isfinite(np.asarray(heading, dtype=np.float64))
    rows = np.flatnonzero(ok)
    offsets = np.arange(-window, window)
    for chunk in np.array_split(rows, max(1, len(rows) // _CHUNK + 1)):
        if len(chunk) == 0:
            continue
        c = np.clip(kk[chunk], 0, M - 1)
        lo = np.maximum(0, c - window)
        hi = np.minimum(M - 1, c + window)  # segments j in [lo, hi)
        j = c[:, None] + offsets[None, :]
        valid = (j >= lo[:, None]) & (j < hi[:, None])
        jc = np.clip(j, 0, M - 2)
        a, ab, len2 = path[jc], ab_all[jc], len2_all[jc]
        ap = pos[chunk][:, None, :] - a
        with np.errstate(invalid="ignore", divide="ignore"):
            tau = np.where(len2 > 0.0, np.einsum("kij,kij->ki", ap, ab) / len2, 0.0)
        tau = np.clip(tau, 0.0, 1.0)
        d = ap - tau[..., None] * ab
        dist2 = np.where(valid, np.einsum("kij,kij->ki", d, d), np.inf)
        dmin = dist2.min(axis=1, keepdims=True)
        near = dist2 <= dmin * (1.0 + 1e-12) + 1e-24
        # among equally near points, the one nearest in index to the reference sample
        pick = np.argmin(np.where(near, np.abs(offsets)[None, :], np.iinfo(np.intp).max), axis=1)
        r = np.arange(len(chunk))
        jj, t = jc[r, pick], tau[r, pick]
        h = hp[jj] + t * wrap_angle(hp[jj + 1] - hp[jj])
        foot = path[jj] + t[:, None] * ab_all[jj]
        dp = pos[chunk] - foot
        ct[chunk] = -np.sin(h) * dp[:, 0] + np.cos(h) * dp[:, 1]
        he[chunk] = wrap_angle(np.asarray(heading)[chunk] - h)
        sn[chunk] = s[jj] + t * (s[jj + 1] - s[jj])
        lag[chunk] = s[c] - sn[chunk]
        edge[chunk] = ((jj == lo) & (lo > 0) & (t == 0.0)) | (
            (jj == hi - 1) & (hi < M - 1) & (t == 1.0)
        )
    return PathFrameErrors(ct, he, lag, sn, edge)
