"""The sweep's grid as data: shipped sweeps by name with their grids (`unimoto list`),
--grid adding or replacing axes, no grid refused, the run count announced, --jobs capped
at the runs, and an exit code that says when runs could not be made."""

from __future__ import annotations

import errno
import json
from pathlib import Path
from typing import Any

import pytest

from unimoto.harness import shipped
from unimoto.harness.batch import workers
from unimoto.harness.batch.grid import merge_axes
from unimoto.harness.batch.sweep_file import read_sweep_file
from unimoto.harness.cli import main

SMALL = """\
name: small
vehicle: unicycle
duration: 0.3
seed: 0
plant: {kind: model, timestep: 0.001}
reference: {path: circle, speed: 1.0}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
"""


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_the_shipped_sweeps_declare_their_grids_and_are_named_in_their_comments() -> None:
    want = {
        "table_7_2_unicycle": [("reference.path", ("circle", "eight"))],
        "table_7_4_motorcycle_mass": [("plant.mass_scale", (1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6))],
        "motorcycle_payload": [
            ("plant.payload_kg", (0, 15, 30, 45, 60, 75)),
            ("estimator.kind", ("hinf", "none")),
        ],
    }
    assert shipped.sweep_names() == sorted(want)
    for name, axes in want.items():
        path = shipped.sweep_path(name)
        assert path is not None
        sw = read_sweep_file(path)
        assert sw.axes == axes and sw.seeds == 3
        text = path.read_text()
        assert "scenarios/sweeps/" not in text  # works from a clone only
        assert f"unimoto sweep {name} " in text


def test_list_shows_the_sweeps_with_their_grids(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _cli(["list"], capsys)
    assert rc == 0
    lines = out.splitlines()
    sweeps = lines[lines.index(next(s for s in lines if s.startswith("sweeps"))) + 1 :]
    assert sweeps[1].split() == [
        "table_7_2_unicycle",
        "reference.path=circle,eight;",
        "3",
        "seeds:",
        "6",
        "runs",
    ]
    assert "plant.payload_kg=0,15,30,45,60,75 x estimator.kind=hinf,none" in sweeps[0]
    assert len(lines) == len(shipped.scenario_names()) + len(shipped.sweep_names()) + 2


def test_a_command_line_axis_replaces_the_files_in_place_or_follows() -> None:
    file_axes = [("a", (1, 2)), ("b", (3,))]
    assert merge_axes(file_axes, [("a", (9,)), ("c", (0,))]) == [
        ("a", (9,)),
        ("b", (3,)),
        ("c", (0,)),
    ]
    assert merge_axes([], [("c", (0,))]) == [("c", (0,))]


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ("grid: [1, 2]\n", "grid: expected a mapping of dotted scenario keys"),
        ("grid: {controller.rho: 5}\n", "grid.controller.rho: expected a non-empty list"),
        ("grid: {controller.rho: []}\n", "grid.controller.rho: expected a non-empty list"),
        ("grid: {seed: [0, 1]}\n", "grid.seed: not a grid key"),
        ("grid: {controller..rho: [1]}\n", "grid.controller..rho: expected a dotted scenario key"),
        ("grid: {controller.rho: [5]}\nseeds: 0\n", "seeds: expected a whole number"),
        ("grid: {controller.rhoo: [5]}\n", "controller.rhoo"),
        ("", "no grid: the file declares no `grid:` and no --grid was given"),
        ("grid: {}\n", "no grid"),
    ],
)
def test_a_bad_or_missing_grid_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: str, needle: str
) -> None:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL + extra)
    out = tmp_path / "out"
    rc, stdout, err = _cli(["sweep", str(path), "--out", str(out)], capsys)
    assert rc == 2, (stdout, err)
    assert len(err.strip().splitlines()) == 1 and err.startswith(f"unimoto: error: {path}"), err
    assert needle in err, err
    assert not out.exists()  # no __base__ files


def test_file_grid_with_command_line_axes_announces_the_runs_and_caps_jobs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL + "grid:\n  controller.rho: [8, 20]\nseeds: 2\n")

    def no_pool(n: int) -> Any:
        raise AssertionError(f"a pool of {n} workers for one run")

    monkeypatch.setattr(workers, "process_pool", no_pool)
    out = tmp_path / "out"
    # --grid replaces the file's rho axis, --seeds its seeds: 1 cell x 1 seed, on 1 process
    argv = ["sweep", str(path), "--grid", "controller.rho=30", "--seeds", "1", "--jobs", "64"]
    rc, stdout, err = _cli([*argv, "--out", str(out)], capsys)
    assert rc == 0, err
    assert err.strip() == "sweep small: 1 cell x 1 seed = 1 run on 1 process"
    rows = json.loads((out / "sweep_small.json").read_text())
    assert [r["controller.rho"] for r in rows] == [30]
    # The file's grid and seeds alone: 2 cells x 2 seeds; an added axis multiplies them.
    monkeypatch.undo()
    argv = ["sweep", str(path), "--grid", "duration=0.2,0.3", "--jobs", "1"]
    rc, stdout, err = _cli([*argv, "--out", str(out)], capsys)
    assert rc == 0, err
    assert err.strip() == "sweep small: 4 cells x 2 seeds = 8 runs on 1 process"
    rows = json.loads((out / "sweep_small.json").read_text())
    assert [(r["controller.rho"], r["duration"], r["runs"]) for r in rows] == [
        (8, 0.2, 2),
        (8, 0.3, 2),
        (20, 0.2, 2),
        (20, 0.3, 2),
    ]


def test_jobs_never_exceed_the_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    assert [workers.worker_count(j, r) for j, r in ((64, 1), (64, 6), (2, 6), (1, 0))] == [
        1,
        6,
        2,
        1,
    ]
    seen: list[int] = []

    def no_pool(n: int) -> Any:
        seen.append(n)
        raise AssertionError(f"a pool of {n} workers for one run")

    monkeypatch.setattr(workers, "process_pool", no_pool)
    (tmp_path / "a.yaml").write_text(SMALL.replace("name: small\n", ""))
    argv = ["suite", str(tmp_path / "a.yaml"), "--jobs", "64", "--update"]
    argv += ["--baseline", str(tmp_path / "b.json"), "--out", str(tmp_path / "out")]
    rc, _, err = _cli(argv, capsys)
    assert rc == 0 and seen == [], err  # one scenario: run here, no pool of 64


def test_a_sweep_whose_runs_could_not_be_made_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import unimoto.harness.run as run_mod

    real = run_mod.run

    def disk_full(**kw: Any) -> Any:
        if kw["scenario"].controller.rho == 20:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(**kw)

    monkeypatch.setattr(run_mod, "run", disk_full)
    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    out = tmp_path / "out"
    argv = ["sweep", str(path), "--grid", "controller.rho=8,20", "--out", str(out)]
    rc, stdout, err = _cli(argv, capsys)
    assert rc == 1, (stdout, err)
    assert err.strip().splitlines()[-1] == (
        "unimoto: 1 of 2 sweep runs could not be made "
        "(status error; first: OSError: [Errno 28] No space left on device)"
    )
    assert "failed in [controller.rho=20]" in stdout  # the table says which cell
    rows = json.loads((out / "sweep_small.json").read_text())
    assert [r["statuses"] for r in rows] == ["ok", "error"]


def test_a_sweep_table_that_cannot_be_written_is_one_line_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from unimoto.harness.batch import sweep as sweep_mod

    def full(path: Path, text: str) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sweep_mod, "write_text_atomic", full)
    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    out = tmp_path / "out"
    rc, _, err = _cli(["sweep", str(path), "--grid", "controller.rho=8", "--out", str(out)], capsys)
    assert rc == 1
    assert err.strip().splitlines()[-1] == (
        f"unimoto: {out.resolve()}/sweep_small.csv: the sweep's table not written: "
        "No space left on device"
    )


def test_a_cell_the_build_refuses_is_a_failed_cell_not_a_failed_sweep(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "small.yaml"
    path.write_text(SMALL)
    grid = "reference.waypoints=[[0,0],[0,0]],[[0,0],[3,1],[6,0]]"
    argv = ["sweep", str(path), "--grid", grid, "--set", "reference.path=waypoints"]
    argv += ["--set", "reference.waypoints=[[0,0],[3,1],[6,0]]"]
    rc, stdout, err = _cli([*argv, "--out", str(tmp_path / "out")], capsys)
    assert rc == 0, err
    assert "repeats waypoints" in stdout  # the table's failure line
    rows = json.loads((tmp_path / "out" / "sweep_small.json").read_text())
    assert [r["statuses"] for r in rows] == ["error", "ok"]
