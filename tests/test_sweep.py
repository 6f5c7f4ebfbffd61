"""The sweep: grid parsing, the table's numbers against the per-run metrics, failing cells,
determinism across jobs and backends (local, Ray), and the command line."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.helpers import cli
from unimoto.harness.batch.grid import Cell, cell_overrides, make_cells, parse_grid, split_values
from unimoto.harness.batch.sweep import Job, aggregate, format_table, make_jobs, sweep, write_table
from unimoto.harness.scenario import parse_override
from unimoto.models.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
# The paper's model as plant (MuJoCo is not the point here), 3 s, seeded input noise so
# that the seeds give different runs.
SMALL = """\
name: small
vehicle: unicycle
duration: 3.0
seed: 0
plant: {kind: model, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.05, y: -0.05, theta: 0.02}
controller: {kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}
disturbance: {input_noise_std: [0.02, 0.02]}
"""
GRID = "controller.rho=8,20"
SEEDS = 2
RMSE_COLS = [f"rmse_{n}_{s}" for n in ("x", "y", "theta") for s in ("mean", "std")]


@pytest.fixture(scope="module")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("scn") / "small.yaml"
    path.write_text(SMALL)
    return path


def _sweep(scenario: Path, out: Path, **kw: Any) -> tuple[list[dict], list[Job], list[dict]]:
    args: dict[str, Any] = dict(
        scenario=scenario,
        grids=[GRID],
        overrides=[],
        seeds=SEEDS,
        jobs=1,
        pool="local",
        address=None,
        out_dir=out,
    )
    args.update(kw)
    return sweep(**args)


@pytest.fixture(scope="module")
def local(
    scenario: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[list[dict], list[Job], list[dict], Path]:
    out = tmp_path_factory.mktemp("sweep_local")
    rows, jobs, results = _sweep(scenario, out)
    return rows, jobs, results, out


# ---------------------------------------------------------------- grid parsing


def test_split_values_keeps_brackets() -> None:
    assert split_values("[[0,0],[1,1]],[[0,0],[2,2]]") == ["[[0,0],[1,1]]", "[[0,0],[2,2]]"]
    assert split_values("{a: 1, b: 2}, 3 ,, x") == ["{a: 1, b: 2}", "3", "x"]


def test_parse_grid_brackets_and_yaml_types() -> None:
    key, vals = parse_grid("reference.waypoints=[[0,0],[1,1]],[[0,0],[2,2]]")
    assert key == "reference.waypoints"
    assert vals == [[[0, 0], [1, 1]], [[0, 0], [2, 2]]]
    key, vals = parse_grid(" plant.mass_scale = 1.0, 2, true, circle, 1e-5, 2.5E3, '1.0'")
    assert key == "plant.mass_scale"
    assert vals == [1.0, 2, True, "circle", 1e-5, 2500.0, "1.0"]
    assert [type(v) for v in vals] == [float, int, bool, str, float, float, str]


@pytest.mark.parametrize(
    ("grids", "needle"),
    [
        (["controller.rho"], "--grid 'controller.rho': expected KEY=V1,V2,..."),
        (["controller.rho="], "needs a key and at least one value"),
        (["=1,2"], "needs a key and at least one value"),
        (["controller.rho=[1,2"], "is not valid YAML"),
        (
            ["controller.rho=1,2", "controller.rho=3"],
            "--grid controller.rho: the key is given twice",
        ),
        (["seed=0,1"], "--grid seed: not a grid key (use --seeds N"),
    ],
)
def test_bad_grid_is_a_one_line_scenario_error(grids: list[str], needle: str) -> None:
    with pytest.raises(ScenarioError) as info:
        make_cells(grids)
    msg = str(info.value)
    assert needle in msg
    assert "\n" not in msg


def test_cells_are_the_product_and_overrides_read_back() -> None:
    cells = make_cells(["controller.rho=8,20", "reference.path=circle,eight,on"])
    assert len(cells) == 6
    assert [c.overrides for c in cells[:3]] == [
        (("controller.rho", 8), ("reference.path", "circle")),
        (("controller.rho", 8), ("reference.path", "eight")),
        (("controller.rho", 8), ("reference.path", True)),  # bare YAML `on` is a boolean
    ]
    # Every override text parses back (as --set does) to the value of the cell.
    values = [1e-5, 1.0, 20, True, "on", "circle", [[0, 0], [1.5, 1]], None]
    cell = Cell(tuple((f"k{i}", v) for i, v in enumerate(values)))
    parsed = [parse_override(t) for t in cell_overrides(cell)]
    assert parsed == [([f"k{i}"], v) for i, v in enumerate(values)]
    assert [type(v) for _, v in parsed] == [type(v) for v in values]


def test_run_names_are_unique_and_keep_the_seed() -> None:
    long = [[i, i % 3] for i in range(40)]
    other = [*long[:-1], [39, 2]]  # differs only at the end, past any cut
    cells = make_cells([f"reference.waypoints={json.dumps(long)},{json.dumps(other)}"])
    jobs = make_jobs("base", 5, cells, 3)
    names = [j.name for j in jobs]
    assert len(set(names)) == 6
    assert [n.rsplit("__", 1)[1] for n in names] == ["seed=5", "seed=6", "seed=7"] * 2
    assert all(len(n) < 160 for n in names)
    assert [j.seed for j in jobs] == [5, 6, 7, 5, 6, 7]
    assert jobs[0].overrides[-2:] == ("seed=5", f"name={names[0]}")


def test_aggregate_over_ok_runs_only() -> None:
    cells = make_cells(["a=1,2,3"])
    jobs = make_jobs("t", 0, cells, 2)
    results = [
        {"status": "ok", "rmse": {"x": 1.0, "y": 0.5}},
        {"status": "ok", "rmse": {"x": 3.0, "y": 0.25}},
        {"status": "ok", "rmse": {"x": 2.0, "y": 1.0}},
        # fell at once: its RMSE (0) covers no motion, it must not pull the mean down
        {"status": "fell", "message": "tipped over", "rmse": {"x": 0.0, "y": 0.0}},
        {"status": "infeasible", "message": "rho too small", "rmse": {"x": 0.0, "y": 0.0}},
        {"status": "error", "message": "boom"},
    ]
    rows = aggregate(cells, jobs, results)
    assert rows[0] == {
        "a": 1,
        "runs": 2,
        "failure_rate": 0.0,
        "statuses": "ok",
        "rmse_x_mean": 2.0,
        "rmse_x_std": 1.0,
        "rmse_y_mean": 0.375,
        "rmse_y_std": 0.125,
    }
    assert rows[1]["failure_rate"] == 0.5
    assert rows[1]["statuses"] == "fell,ok"
    assert (rows[1]["rmse_x_mean"], rows[1]["rmse_x_std"]) == (2.0, 0.0)
    assert rows[1]["failures"] == "tipped over"
    assert rows[2]["failure_rate"] == 1.0
    assert rows[2]["statuses"] == "error,infeasible"
    assert all(rows[2][c] is None for c in ("rmse_x_mean", "rmse_x_std", "rmse_y_mean"))
    assert rows[2]["failures"] == "rho too small; boom"


# ---------------------------------------------------------------- a small sweep


def test_table_matches_the_per_run_files(local: tuple) -> None:
    rows, jobs, results, out = local
    assert [r["controller.rho"] for r in rows] == [8, 20]
    assert len(jobs) == len(results) == 2 * SEEDS
    # one .json/.rrd/.npz per run, and nothing else
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f"{j.name}{ext}" for j in jobs for ext in (".json", ".npz", ".rrd")
    )
    for ci, row in enumerate(rows):
        mine = [j for j in jobs if j.cell == ci]
        assert [j.seed for j in mine] == [0, 1]
        metrics = [json.loads((out / f"{j.name}.json").read_text()) for j in mine]
        assert [m["status"] for m in metrics] == ["ok", "ok"]
        assert [m["seed"] for m in metrics] == [0, 1]
        assert row["runs"] == SEEDS
        assert row["failure_rate"] == 0.0
        assert row["statuses"] == "ok"
        assert "failures" not in row
        for n in ("x", "y", "theta"):
            vals = [m["rmse"][n] for m in metrics]
            assert vals[0] != vals[1]  # the seeds really differ
            mean = sum(vals) / len(vals)
            std = (sum((v - mean) ** 2 for v in vals) / len(vals)) ** 0.5
            assert row[f"rmse_{n}_mean"] == pytest.approx(mean, rel=1e-12, abs=0)
            assert row[f"rmse_{n}_std"] == pytest.approx(std, rel=1e-12, abs=0)
            assert 0 < row[f"rmse_{n}_std"] < row[f"rmse_{n}_mean"] < 0.05
    # the two rho values give different closed loops
    assert rows[0]["rmse_x_mean"] != rows[1]["rmse_x_mean"]


def test_jobs_2_gives_identical_rows(scenario: Path, local: tuple, tmp_path: Path) -> None:
    rows1, jobs1, results1, _ = local
    rows2, jobs2, results2 = _sweep(scenario, tmp_path, jobs=2)
    assert rows2 == rows1  # dict equality: bit-identical floats
    assert [j.name for j in jobs2] == [j.name for j in jobs1]
    assert [r["rmse"] for r in results2] == [r["rmse"] for r in results1]


def test_csv_and_json_tables_agree_with_rows(local: tuple, tmp_path: Path) -> None:
    rows = local[0]
    csv_path, json_path = write_table(rows, tmp_path, "sweep_small")
    assert (csv_path.name, json_path.name) == ("sweep_small.csv", "sweep_small.json")
    assert json.loads(json_path.read_text()) == rows
    with csv_path.open(newline="") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == list(rows[0])
    assert len(table) == len(rows)
    for got, want in zip(table, rows, strict=True):
        assert int(got["controller.rho"]) == want["controller.rho"]
        assert int(got["runs"]) == want["runs"]
        assert got["statuses"] == want["statuses"]
        for col in ("failure_rate", *RMSE_COLS):
            assert float(got[col]) == want[col]  # repr round-trips a float exactly


def test_failing_cell_is_recorded_and_the_sweep_goes_on(scenario: Path, tmp_path: Path) -> None:
    rows, jobs, results = _sweep(
        scenario,
        tmp_path,
        grids=["controller.rho=0.01,20"],
        overrides=["controller.on_infeasible=error", "duration=1.0"],
    )
    bad, good = rows
    assert bad["controller.rho"] == 0.01
    assert bad["failure_rate"] == 1.0
    assert bad["statuses"] == "infeasible"
    assert "Riccati equation infeasible at rho=0.01" in bad["failures"]
    assert all(bad[c] is None for c in RMSE_COLS)
    assert good["failure_rate"] == 0.0
    assert good["statuses"] == "ok"
    assert all(good[c] is not None and good[c] >= 0 for c in RMSE_COLS)
    for j in jobs:  # the failed runs still wrote their files and say why
        m = json.loads((tmp_path / f"{j.name}.json").read_text())
        assert m["status"] == ("infeasible" if j.cell == 0 else "ok")
        assert (tmp_path / f"{j.name}.rrd").exists() and (tmp_path / f"{j.name}.npz").exists()
    assert format_table(rows).splitlines()[1].split()[-6:] == ["-"] * 6


# ---------------------------------------------------------------- Ray


def test_ray_backend_gives_the_local_rows(
    scenario: Path, local: tuple, quiet_ray: Any, tmp_path: Path
) -> None:
    rows, jobs, results = _sweep(scenario, tmp_path, pool="ray", jobs=2)
    assert not quiet_ray.is_initialized()  # the Ray it started is shut down
    assert rows == local[0]
    assert [r["status"] for r in results] == ["ok"] * len(jobs)
    assert sorted(p.name for p in tmp_path.glob("*.json")) == sorted(f"{j.name}.json" for j in jobs)


# ---------------------------------------------------------------- command line


def test_cli_sweep_prints_the_table(scenario: Path, local: tuple, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ("sweep", str(scenario), "--grid", GRID, "--seeds", str(SEEDS), "--jobs", "1")
    p = cli(*args, "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    header, *body = p.stdout.splitlines()
    assert header.split() == [
        "controller.rho",
        "runs",
        "failure_rate",
        "statuses",
        *RMSE_COLS,
    ]
    assert [line.split()[0] for line in body[:2]] == ["8", "20"]
    # the printed numbers are those of the same sweep run in-process
    assert p.stdout.startswith(format_table(local[0]) + "\n")
    table = json.loads((out / "sweep_small.json").read_text())
    assert table == local[0]
    assert np.isclose(float(body[0].split()[4]), local[0][0]["rmse_x_mean"], rtol=2e-3)


@pytest.mark.parametrize(
    ("grid", "needle"),
    [("controller.rho", "expected KEY=V1,V2"), ("controller.rho=-1,2", "controller.rho")],
)
def test_cli_bad_grid_exits_2(scenario: Path, tmp_path: Path, grid: str, needle: str) -> None:
    out = tmp_path / "out"
    p = cli("sweep", str(scenario), "--grid", grid, "--out", str(out), cwd=tmp_path)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("unimoto: error:") and needle in lines[0]
    assert "Traceback" not in p.stderr
    assert not out.exists()  # nothing ran, nothing written
