"""PNG figures of a run: files, pixel sizes, and what the axes hold."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from unimoto.harness.output.arrays import RunArrays
from unimoto.harness.output.plot import (
    CHECK_KINDS,
    KINDS,
    check_figures,
    errors_figure,
    figure_pixels,
    force_windows,
    inputs_figure,
    path_figure,
    plot_run,
    states_figure,
)
from unimoto.models.base import wrap_angle


def make_arrays(n_steps: int = 300, *, seed: int = 0, estimate: bool = True) -> RunArrays:
    """A seeded noisy run on a circle of radius 3 m centred at (1, -2), heading unwrapped once."""
    rng = np.random.default_rng(seed)
    a = RunArrays.allocate(
        n_steps, ("x", "y", "theta"), ("v", "omega"), with_estimate=estimate, angle_states=(2,)
    )
    N = n_steps + 1
    t = np.arange(N) * 0.02
    ang = 0.4 * t
    a.t[:] = t
    a.x_ref[:] = np.column_stack([1 + 3 * np.cos(ang), -2 + 3 * np.sin(ang), ang + np.pi / 2])
    a.x[:] = a.x_ref + 0.02 * rng.standard_normal((N, 3))
    a.x[:, 2] += 2 * np.pi * (t > 2.0)
    a.u[:] = np.array([1.2, 0.4]) + 0.01 * rng.standard_normal((N, 2))
    a.u_ref[:] = [1.2, 0.4]
    a.vel[:] = np.column_stack([-np.sin(ang), np.cos(ang)]) * 1.2
    if estimate:
        assert a.x_hat is not None
        a.x_hat[:] = a.x + 0.01 * rng.standard_normal((N, 3))
    a.rho_used[1:] = 10.0
    a.solve_us[1:] = 50.0 + rng.random(N - 1)
    a.feasible[5] = False
    return a


def test_four_pngs_with_expected_pixel_sizes(tmp_path: Path) -> None:
    a = make_arrays()
    paths = plot_run(a, out_dir=tmp_path / "plots", stem="circle", title="circle")
    kinds = (*KINDS, "path_frame")  # no filter covariance, no Riccati P: no other checks
    assert [p.name for p in paths] == [f"circle_{k}.png" for k in kinds]
    for kind, p in zip(kinds, paths, strict=True):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(p)
        assert img.shape[:2] == figure_pixels(kind, a), kind
        assert img[..., :3].std() > 0.01  # something was drawn
    # The inputs figure has two more rows (rho used, solve time) when a Riccati solver ran.
    assert figure_pixels("inputs", a) == (720, 800)
    b = make_arrays(estimate=False)
    b.rho_used[:] = np.nan
    b.solve_us[:] = np.nan
    assert figure_pixels("inputs", b) == (360, 800)  # two rows of 1.8 in
    (p_inputs,) = [p for p in plot_run(b, out_dir=tmp_path, stem="b") if "inputs" in p.name]
    assert mpimg.imread(p_inputs).shape[:2] == (360, 800)


def test_path_figure_contains_reference_and_keeps_colours() -> None:
    a = make_arrays()
    ax = path_figure(a).axes[0]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    ref = a.x_ref[:, :2]
    assert x0 <= ref[:, 0].min() and ref[:, 0].max() <= x1
    assert y0 <= ref[:, 1].min() and ref[:, 1].max() <= y1
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert lines["reference"].get_color() == "red"
    assert lines["true"].get_color() == "blue"
    assert lines["estimate"].get_color() == "green"
    assert lines["estimate"].get_linestyle() == "--"
    np.testing.assert_array_equal(lines["true"].get_xydata(), a.x[:, :2])
    assert "estimate" not in {
        ln.get_label() for ln in path_figure(make_arrays(estimate=False)).axes[0].get_lines()
    }


def test_states_and_errors_hold_the_run() -> None:
    a = make_arrays(seed=5)
    fig = states_figure(a)
    assert len(fig.axes) == 3
    theta = {ln.get_label(): ln.get_ydata() for ln in fig.axes[2].get_lines()}
    np.testing.assert_array_equal(theta["reference"], a.x_ref[:, 2])
    # The true heading, drawn on the reference's branch: its 2 pi jump is gone.
    np.testing.assert_array_equal(
        theta["true"], a.x_ref[:, 2] + wrap_angle(a.x[:, 2] - a.x_ref[:, 2])
    )
    assert np.max(np.abs(np.diff(theta["true"]))) < 0.5 < np.max(np.abs(np.diff(a.x[:, 2])))
    e = errors_figure(a).axes[2].get_lines()[0].get_ydata()
    np.testing.assert_array_equal(e, wrap_angle(a.x[:, 2] - a.x_ref[:, 2]))
    assert np.max(np.abs(e)) < 0.2  # the 2 pi jump in the true heading is wrapped away


def with_checks(a: RunArrays) -> RunArrays:
    """make_arrays' run with a filter covariance, measurements and a Riccati P, A, B."""
    rng = np.random.default_rng(9)
    N, n = len(a.t), 3
    a.allocate_checks(estimate=True, riccati=True)
    assert a.P_hat is not None and a.P_prior is not None and a.z_meas is not None
    assert a.x_prior is not None and a.x_hat is not None
    assert a.P_ctrl is not None and a.A_lin is not None and a.B_lin is not None
    a.P_hat[:] = np.eye(n) * 1e-4
    a.P_prior[:] = np.eye(n) * 1e-4
    a.x_prior[:] = a.x_hat
    a.z_meas[:, :2] = a.x[:, :2] + 0.01 * rng.standard_normal((N, 2))
    a.meas_std = np.array([0.01, 0.01, np.nan])
    a.P_ctrl[:-1] = np.eye(n)
    a.A_lin[:-1] = 0.0
    a.B_lin[:-1] = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    a.ctrl_Q = np.eye(n) * 10.0
    return a


def test_every_axis_has_a_unit_and_every_line_a_legend_entry() -> None:
    a = with_checks(make_arrays())
    figs = [path_figure(a), states_figure(a), errors_figure(a), inputs_figure(a)]
    checks = check_figures(a)
    assert list(checks) == list(CHECK_KINDS)
    for fig in figs + list(checks.values()):
        for ax in fig.axes:
            assert "[" in ax.get_ylabel() and "]" in ax.get_ylabel(), ax.get_ylabel()
            legend = ax.get_legend()
            assert legend is not None
            shown = {t.get_text() for t in legend.get_texts()}
            for ln in ax.get_lines():
                label = ln.get_label()
                # a line without an entry is only the second edge of a band already named
                assert label in shown or (label == "_nolegend_" and "95 % band" in shown)
    # reference and true told apart by line style, not only colour
    for fig in (path_figure(a), states_figure(a)):
        lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
        assert lines["reference"].get_linestyle() != lines["true"].get_linestyle()
    assert "true - reference" in errors_figure(a)._suptitle.get_text()  # type: ignore[union-attr]
    labels = [ax.get_legend().get_texts()[0].get_text() for ax in checks["path_frame"].axes]
    assert "left of the path +" in labels[0] and "behind the reference point +" in labels[2]


def test_check_figures_draw_the_run_s_series() -> None:
    a = with_checks(make_arrays(seed=3))
    checks = check_figures(a)
    nees = {ln.get_label(): ln.get_ydata() for ln in checks["consistency"].axes[0].get_lines()}
    (key,) = [k for k in nees if k.startswith("NEES")]
    e = a.x_hat - a.x  # type: ignore[operator]
    np.testing.assert_allclose(nees[key], np.sum(e**2, axis=1) / 1e-4, rtol=1e-9)
    band = nees["95 % band"]
    assert band[0] == pytest.approx(0.2157952826, rel=1e-8)  # chi2(3).ppf(0.025)


def lane_change_arrays(n_steps: int = 3000) -> RunArrays:
    """A 3.5 m lane change over 150 m at 5 m/s: the motorcycle's path shape."""
    a = make_arrays(n_steps, estimate=False)
    t = a.t
    x = 5.0 * t * 150.0 / (5.0 * t[-1])
    y = 3.5 / (1.0 + np.exp(-(x - 40.0) / 4.0))
    a.x_ref[:, 0], a.x_ref[:, 1] = x, y
    a.x[:, 0], a.x[:, 1] = x, y + 0.01 * np.sin(t)
    return a


def test_lane_change_path_is_readable_not_a_flat_line() -> None:
    ax = path_figure(lane_change_arrays()).axes[0]
    assert ax.get_aspect() == "auto"  # each axis on its own span, said in the label
    assert "not to scale" in ax.get_ylabel()
    y0, y1 = ax.get_ylim()
    assert y0 < 0.0 and 3.5 < y1 < 6.0  # the y-range is set to the path
    # The 3.5 m of the lane change take more than half of the plot's height in pixels
    # (with equal axes they took under 3 %).
    fig = ax.figure
    fig.canvas.draw()
    (_, p0), (_, p1) = ax.transData.transform([(75.0, 0.0), (75.0, 3.5)])
    assert (p1 - p0) > 0.5 * ax.get_window_extent().height
    # A path whose spans are comparable (the circle) keeps equal axes.
    assert path_figure(make_arrays()).axes[0].get_aspect() == 1.0


def test_legends_do_not_cover_the_data() -> None:
    a = with_checks(make_arrays())
    figs = [path_figure(a), states_figure(a), errors_figure(a), inputs_figure(a)]
    figs += list(check_figures(a).values())
    for fig in figs:
        fig.canvas.draw()
        for ax in fig.axes:
            legend = ax.get_legend()
            assert legend is not None
            box, area = legend.get_window_extent(), ax.get_window_extent()
            assert not box.overlaps(area), (ax.get_ylabel(), box, area)
            # and it is inside the figure, not cut off
            fig_box = fig.bbox
            assert box.x1 <= fig_box.x1 + 1 and box.y0 >= fig_box.y0 - 1


def test_attenuation_axes_say_what_they_hold() -> None:
    a = with_checks(make_arrays())
    ax_run, ax_d = check_figures(a)["attenuation"].axes
    assert "weighted e^2 s" not in ax_run.get_ylabel()
    assert ax_run.get_ylabel().startswith("error energy")
    assert "time integrals of" in ax_run.get_title() and "m, rad" in ax_run.get_title()
    assert "m/s, rad/s" in ax_d.get_title()  # d is in the units of the state rates


def test_injected_forces_are_shaded_where_they_act() -> None:
    """A push over control periods 100-104 and a gust from 200 to the end: the states and
    errors figures shade exactly [t_100, t_105) and [t_200, t_end) on every axis."""
    a = make_arrays(seed=2)
    N = len(a.t)
    a.d_wrench = np.zeros((N, 6))
    a.d_wrench[100:105, 1] = 400.0
    a.d_wrench[200:, 0] = 5.0
    want = [(a.t[100], a.t[105]), (a.t[200], a.t[N - 1])]
    np.testing.assert_allclose(force_windows(a), want, rtol=1e-12)
    for fig in (states_figure(a), errors_figure(a)):
        for ax in fig.axes:
            got = [(p.get_x(), p.get_x() + p.get_width()) for p in ax.patches]
            np.testing.assert_allclose(got, want, rtol=1e-12)
    assert force_windows(make_arrays(seed=2)) == []  # no forces, no shading
