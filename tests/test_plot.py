"""PNG figures of a run: files, pixel sizes, and what the axes hold."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import numpy as np

from unimoto.harness.output.arrays import RunArrays
from unimoto.harness.output.plot import (
    KINDS,
    errors_figure,
    figure_pixels,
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
    assert [p.name for p in paths] == [f"circle_{k}.png" for k in KINDS]
    for kind, p in zip(KINDS, paths, strict=True):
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
