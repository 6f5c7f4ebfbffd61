"""`unimoto compare`: the table's figures are the runs' own, the PNG overlays their arrays."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from tests.helpers import cli
from unimoto.harness.output.arrays import load_arrays, tracking_errors
from unimoto.harness.output.compare import (
    FIGURE_IN,
    compare_figure,
    format_table,
    load_runs,
    settle_time,
    table_rows,
)

SHORT = """\
vehicle: unicycle
duration: 3.0
seed: 0
plant: {kind: model, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.2, y: -0.1, theta: 0.1}
controller: {kind: KIND, rate_hz: 100}
"""


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    d = tmp_path_factory.mktemp("compare")
    paths = []
    for kind in ("hinf", "lqr"):
        scn = d / f"short_{kind}.yaml"
        scn.write_text(SHORT.replace("KIND", kind))
        res = cli("run", str(scn), "--out", str(d / "runs"), cwd=d)
        assert res.returncode == 0, res.stderr
        paths.append(d / "runs" / f"short_{kind}.json")
    return paths


def test_table_carries_each_runs_metrics(two_runs: list[Path]) -> None:
    runs = load_runs(two_runs, with_arrays=False)
    rows = table_rows(runs)
    header, body = rows[0], rows[1:]
    assert [r[0] for r in body] == ["short_hinf", "short_lqr"]
    assert [r[1] for r in body] == ["hinf", "lqr"]
    for row, path in zip(body, two_runs, strict=True):
        m = json.loads(path.read_text())
        cell = dict(zip(header, row, strict=True))
        assert float(cell["rmse xy"]) == pytest.approx(
            math.hypot(m["rmse"]["x"], m["rmse"]["y"]), rel=1e-3
        )
        for s in ("x", "y", "theta"):
            assert float(cell[s]) == pytest.approx(m["rmse"][s], rel=1e-3)
            assert float(cell[f"late {s}"]) == pytest.approx(m["late_rmse"][s], rel=1e-3)
    md = format_table(rows, markdown=True).splitlines()
    assert len(md) == 2 + len(body) and md[1].startswith("|---")


def test_figure_plots_the_runs_errors(two_runs: list[Path]) -> None:
    runs = load_runs(two_runs)
    fig = compare_figure(runs)
    ax_pos = fig.axes[1]
    for line, path in zip(ax_pos.lines, two_runs, strict=True):
        a = load_arrays(path.with_suffix(".npz"))
        e = tracking_errors(a)
        d = np.hypot(e[:, 0], e[:, 1])
        np.testing.assert_allclose(line.get_ydata(), d, rtol=0, atol=0)
        # Settled: within 1 cm from then to the end, and not at the sample before.
        s = settle_time(a)
        assert s is not None and 0.0 < s < a.t[-1]
        i = int(np.searchsorted(a.t, s))
        assert a.t[i] == s and np.all(d[i:] < 0.01) and d[i - 1] >= 0.01


def test_cli_writes_one_png(two_runs: list[Path], tmp_path: Path) -> None:
    png = tmp_path / "side.png"
    res = cli("compare", *map(str, two_runs), "--png", str(png), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "short_hinf" in res.stdout and "short_lqr" in res.stdout
    h, w = imread(png).shape[:2]
    assert (w, h) == (round(FIGURE_IN[0] * 100), round(FIGURE_IN[1] * 100))


@pytest.mark.parametrize("bad", ["missing", "not_json", "not_metrics", "no_arrays"])
def test_bad_run_file_exits_2_and_writes_nothing(
    two_runs: list[Path], tmp_path: Path, bad: str
) -> None:
    target = tmp_path / f"{bad}.json"
    if bad == "not_json":
        target.write_text("{")
    elif bad == "not_metrics":
        target.write_text('{"a": 1}')
    elif bad == "no_arrays":
        m = json.loads(two_runs[0].read_text())
        m["arrays"] = str(tmp_path / "gone.npz")
        target.write_text(json.dumps(m))
    png = tmp_path / "out" / "c.png"
    res = cli("compare", str(two_runs[0]), str(target), "--png", str(png), cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and str(tmp_path) in lines[0], res.stderr
    assert not png.parent.exists()


@pytest.fixture(scope="module")
def rho_runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """One scenario at rho 10 and at rho 20, each in its own folder."""
    d = tmp_path_factory.mktemp("rho")
    scn = d / "short_rho.yaml"
    scn.write_text(SHORT.replace("KIND", "hinf"))
    paths = []
    for rho in ("10", "20"):
        res = cli("run", str(scn), "--out", str(d / rho), "--set", f"controller.rho={rho}", cwd=d)
        assert res.returncode == 0, res.stderr
        paths.append(d / rho / "short_rho.json")
    return paths


def test_runs_of_one_scenario_are_labelled_by_the_settings_that_differ(
    rho_runs: list[Path], tmp_path: Path
) -> None:
    runs = load_runs(rho_runs, with_arrays=False)
    assert [r.label for r in runs] == ["rho=10", "rho=20"]  # both read `hinf` before
    rows = table_rows(runs)
    header, body = rows[0], rows[1:]
    assert header[:3] == ("run", "controller", "rho")
    assert [r[2] for r in body] == ["10", "20"] and [r[1] for r in body] == ["hinf", "hinf"]
    res = cli("compare", *map(str, rho_runs), "--png", str(tmp_path / "c.png"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "rho=10" in res.stdout and "rho=20" in res.stdout
    # An older JSON without settings still compares, and says so.
    old = tmp_path / "old" / "short_rho.json"
    old.parent.mkdir()
    m = json.loads(rho_runs[1].read_text())
    del m["settings"]
    old.write_text(json.dumps(m))
    (old.parent / "short_rho.npz").write_bytes(rho_runs[1].with_suffix(".npz").read_bytes())
    res = cli("compare", str(rho_runs[0]), str(old), "--no-png", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "settings not recorded" in res.stdout


def _one_line_exit_2(res: object, *names: str) -> str:
    assert getattr(res, "returncode") == 2, getattr(res, "stderr")  # noqa: B009
    lines = str(getattr(res, "stderr")).strip().splitlines()  # noqa: B009
    assert len(lines) == 1, lines
    for name in names:
        assert name in lines[0], lines[0]
    return lines[0]


def test_arrays_of_another_run_are_refused(rho_runs: list[Path], tmp_path: Path) -> None:
    """A JSON beside the .npz of another run (rho 20's arrays under rho 10's name)."""
    mixed = tmp_path / "mixed" / "short_rho.json"
    mixed.parent.mkdir()
    mixed.write_text(rho_runs[0].read_text())
    (mixed.parent / "short_rho.npz").write_bytes(rho_runs[1].with_suffix(".npz").read_bytes())
    line = _one_line_exit_2(cli("plot", str(mixed), cwd=tmp_path), str(mixed))
    assert "belongs to another run" in line
    assert not list(mixed.parent.glob("*.png"))
    png = tmp_path / "figs" / "c.png"
    res = cli("compare", str(rho_runs[0]), str(mixed), "--png", str(png), cwd=tmp_path)
    assert "belongs to another run" in _one_line_exit_2(res, str(mixed))
    assert not png.parent.exists()


@pytest.mark.parametrize("fault", ["truncated", "unequal_lengths"])
def test_broken_arrays_are_refused_in_one_line(
    rho_runs: list[Path], tmp_path: Path, fault: str
) -> None:
    run = tmp_path / "short_rho.json"
    run.write_text(rho_runs[0].read_text())
    npz = run.with_suffix(".npz")
    good = rho_runs[0].with_suffix(".npz")
    if fault == "truncated":
        data = good.read_bytes()
        npz.write_bytes(data[: len(data) // 2])
        what = "not a whole .npz"
    else:
        with np.load(good) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["x"] = arrays["x"][:-1]
        np.savez(npz, **arrays)  # type: ignore[arg-type]
        what = "x has"
    for args in (("plot", str(run)), ("compare", str(run), "--no-png")):
        line = _one_line_exit_2(cli(*args, cwd=tmp_path), str(npz))
        assert what in line and "Traceback" not in line


def test_compare_png_into_a_folder_reports_the_final_path(
    two_runs: list[Path], tmp_path: Path
) -> None:
    folder = tmp_path / "figures"
    folder.mkdir()
    res = cli("compare", *map(str, two_runs), "--png", str(folder), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    final = folder / "compare.png"
    assert res.stdout.strip().splitlines()[-1] == str(final)
    assert ".part" not in res.stdout
    assert [p.name for p in folder.iterdir()] == ["compare.png"]
    assert imread(final).shape[0] > 0
