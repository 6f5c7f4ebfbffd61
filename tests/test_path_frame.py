"""Path-frame errors on paths of known geometry."""

from __future__ import annotations

import numpy as np
import pytest

from unimoto.harness.output.path_frame import (
    arc_length,
    path_frame_errors,
    window_samples,
)

R, V, DT = 2.0, 1.0, 0.01
W = window_samples(2.0, DT)


def circle(t: np.ndarray, radius: float = R) -> tuple[np.ndarray, np.ndarray]:
    """Counter-clockwise circle at speed V: positions (N x 2) and headings (N,)."""
    phi = V * t / R
    return radius * np.column_stack((np.cos(phi), np.sin(phi))), phi + np.pi / 2


def test_window_in_samples() -> None:
    assert window_samples(2.0, 0.01) == 200
    assert window_samples(0.015, 0.01) == 2


def test_circle_at_a_constant_offset_gives_the_offset_and_no_lag() -> None:
    t = np.arange(0.0, 20.0, DT)  # more than one and a half laps
    path, h = circle(t)
    for delta, expected in ((0.1, -0.1), (-0.1, 0.1)):  # outside = right of a left turn
        pos, _ = circle(t, R + delta)
        out = path_frame_errors(pos, h, path, h, window=W)
        chord = (V * DT) ** 2 / (8 * R)  # 6e-6 m: the polyline's sagitta
        np.testing.assert_allclose(out.cross_track, expected, atol=2 * chord)
        np.testing.assert_allclose(out.lag, 0.0, atol=V * DT * 0.06)
        np.testing.assert_allclose(out.heading, 0.0, atol=1e-3)
        assert not out.at_edge.any()


def test_late_on_the_right_line_has_zero_cross_track_and_a_lag() -> None:
    t = np.arange(0.0, 20.0, DT)
    path, h = circle(t)
    late = 0.505  # s, not a whole number of samples
    pos, hv = circle(t - late)
    out = path_frame_errors(pos, hv, path, h, window=W)
    k = t > late + 0.1
    np.testing.assert_allclose(out.cross_track[k], 0.0, atol=(V * DT) ** 2 / (8 * R))
    np.testing.assert_allclose(out.lag[k], V * late, rtol=1e-5)
    np.testing.assert_allclose(out.heading[k], 0.0, atol=1e-6)
    # the time-indexed position error is 2 R sin(late V / 2R), not zero
    e_time = np.hypot(*(pos - path)[k].T)
    assert np.all(e_time > 0.5)


def test_the_window_keeps_the_eight_on_its_own_lobe_at_the_crossing() -> None:
    # lemniscate of Gerono: x = a sin(w t), y = a sin(w t) cos(w t); it crosses itself
    # at the origin at t = 0, pi/w, 2 pi/w, ...
    a, w = 3.0, 0.25
    t = np.arange(0.0, 2 * np.pi / w, DT)
    path = np.column_stack((a * np.sin(w * t), a * np.sin(w * t) * np.cos(w * t)))
    vel = np.column_stack((a * w * np.cos(w * t), a * w * np.cos(2 * w * t)))
    h = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    delta = 0.05
    normal = np.column_stack((-np.sin(h), np.cos(h)))
    pos = path + delta * normal  # 5 cm to the left all the way round
    out = path_frame_errors(pos, h, path, h, window=window_samples(2.0, DT))
    np.testing.assert_allclose(out.cross_track, delta, atol=1e-4)
    np.testing.assert_allclose(out.lag, 0.0, atol=1e-3)
    # a search over the whole path jumps to the other lobe near the crossing
    k = np.argmin(np.abs(t - np.pi / w))
    whole = path_frame_errors(pos, h, path, h, window=len(t))
    s = arc_length(path)
    assert abs(whole.lag[k]) > 0.1 * s[-1]
    assert abs(out.lag[k]) < 1e-3


def test_a_reversal_on_the_same_line_takes_the_leg_nearest_in_time() -> None:
    # forward along +x to x = 1, then back along the same line, facing +x throughout
    t = np.arange(0.0, 4.0, DT)
    x = np.where(t < 2.0, 0.5 * t, 2.0 - 0.5 * t)
    path = np.column_stack((x, np.zeros_like(x)))
    h = np.zeros_like(x)  # the reference faces +x forward and while reversing
    pos = path + np.array([0.0, 0.03])
    out = path_frame_errors(pos, h, path, h, window=window_samples(2.0, DT))
    np.testing.assert_allclose(out.cross_track, 0.03, atol=1e-12)  # left of the facing
    np.testing.assert_allclose(out.lag, 0.0, atol=1e-12)
    # arc length keeps growing through the reversal
    assert arc_length(path)[-1] == pytest.approx(2.0 - 0.5 * DT, rel=1e-9)


def test_far_behind_its_reference_point_is_flagged_at_the_window_edge() -> None:
    t = np.arange(0.0, 20.0, DT)
    path, h = circle(t)
    pos, hv = circle(t - 3.0)  # 3 s late, window 2 s
    out = path_frame_errors(pos, hv, path, h, window=W)
    assert out.at_edge[t > 3.5].all()
