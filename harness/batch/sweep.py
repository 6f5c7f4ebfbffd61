"""Sweeps: the cartesian product of a grid's axes times N seeds of one scenario.

The grid is data: a sweep file's `grid:` key (harness/batch/sweep_file.py), with
`--grid KEY=V1,V2,...` adding or replacing axes (harness/batch/grid.py). A sweep without
any axis is refused. Once every cell has been validated, the number of runs (cells x
seeds) is announced on stderr, before the first run; never more workers start than there
are runs.

Each run is a normal run (its own .json, .npz and .rrd under the sweep's folder).
The result is a table, one row per grid cell: mean and standard deviation of
each RMSE over the seeds whose run is ok, and the failure rate (runs whose status
is not ok; a failed run's RMSE covers only the time before it stopped).
It is printed, and written as CSV and JSON. A failing run is recorded and the
sweep goes on (a cell whose settings the build refuses is a failed cell too); a run that
could not be made at all (an exception such as a full disk, a worker that died) makes
the command exit 1 after the table.
Results are sorted by cell and seed before aggregation, so the table does not depend
on the backend or on the number of jobs. SIGINT or SIGTERM stops the sweep
(harness/batch/workers.py): the runs in progress end `interrupted` with their files,
no table is written, and the exit code is 128 + the signal.

Backends: `local` (a process pool; each worker keeps its compiled MuJoCo model
between runs) and `ray` (Ray tasks on an existing cluster or a local one; the
optional extra `pip install 'unimoto[ray]'`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import re
import signal
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from unimoto.harness.batch.grid import (
    Cell,
    cell_overrides,
    cells_of,
    command_line_axes,
    merge_axes,
    short,
    yaml_text,
)
from unimoto.harness.batch.sweep_file import SweepFile, read_sweep_file
from unimoto.harness.batch.workers import (
    died,
    ray_map,
    run_all,
    stop_on_signals,
    worker_count,
    worker_plants,
)
from unimoto.harness.loop import StopFlag
from unimoto.harness.output.atomic import write_text_atomic
from unimoto.harness.plants.cache import PlantCache
from unimoto.harness.scenario import Scenario
from unimoto.models.errors import ScenarioError, UnimotoError

# The mark of a run that could not be made at all (an exception other than a refused
# setting, a worker that died): the sweep then exits 1. A refused setting is a failed cell.
FAULT = "fault"


@dataclass(frozen=True)
class Job:
    cell: int
    seed: int
    name: str
    overrides: tuple[str, ...]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", text).strip("_")[:120]


def _cell_slug(label: str) -> str:
    """The label as a file-name part; a label that had to be altered or cut gets a hash,
    so that two cells never share a run name (and a file)."""
    slug = _slug(label)
    if slug == label and len(slug) <= 80:
        return slug
    return f"{slug[:70]}-{hashlib.sha1(label.encode()).hexdigest()[:8]}"


def make_jobs(base_name: str, base_seed: int, cells: list[Cell], seeds: int) -> list[Job]:
    jobs = []
    base = _slug(base_name)[:60] or "run"
    for ci, cell in enumerate(cells):
        for s in range(seeds):
            seed = base_seed + s
            # The seed suffix is never cut: each run has its own files.
            name = f"{base}__{_cell_slug(cell.label)}__seed={seed}"
            jobs.append(
                Job(
                    ci,
                    seed,
                    name,
                    (*cell_overrides(cell), f"seed={seed}", f"name={yaml_text(name)}"),
                )
            )
    return jobs


def load_cell(raw: dict[str, Any], source: str, overrides: list[str]) -> Scenario:
    """The scenario of a sweep file's tree with `overrides` (one-line ScenarioError)."""
    from unimoto.harness.scenario import apply_overrides, validate

    return validate(apply_overrides(raw, overrides), source=source)


def run_job(
    raw: dict[str, Any],
    source: str,
    overrides: tuple[str, ...],
    out_dir: str,
    backend: str = "auto",
    plants: PlantCache | None = None,
    stop: StopFlag | None = None,
) -> dict[str, Any]:
    """One run of a sweep (here, or in a worker, which keeps its own plants); a failure of
    any kind is returned, not raised."""
    from unimoto.harness.run import run

    try:
        scn = load_cell(raw, source, list(overrides))
        plants = plants if plants is not None else worker_plants()
        return run(
            scenario=scn,
            out_dir=Path(out_dir),
            source=source,
            plants=plants,
            stop=stop,
            backend=backend,  # type: ignore[arg-type]
        ).metrics
    except ScenarioError as exc:  # settings the build refuses: a failed cell of the table
        return {"status": "error", "message": f"ScenarioError: {exc}"}
    except Exception as exc:  # the run could not be made (a full disk): the sweep fails too
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}", FAULT: True}


def aggregate(
    cells: list[Cell], jobs: list[Job], results: list[dict[str, Any]]
) -> list[dict[str, Any]]:
    """Rows of the table: per cell, mean/std of each RMSE over its seeds and the failure rate.

    The RMSE statistics are over the runs whose status is ok. A failed run's RMSE covers
    only the time before it stopped (an infeasible run at t = 0 has RMSE 0), so it is
    left out and counted in failure_rate; a cell without an ok run shows None ('-').
    The std is the population std (ddof = 0) over the seeds.
    """
    rows = []
    names: list[str] = []  # the RMSE columns, the same for every row
    for m in results:
        for n in m.get("rmse") or {}:
            if n not in names:
                names.append(n)
    for ci, cell in enumerate(cells):
        mine = [m for j, m in zip(jobs, results, strict=True) if j.cell == ci]
        row: dict[str, Any] = {k: v for k, v in cell.overrides}
        row["runs"] = len(mine)
        ok = [m for m in mine if m.get("status") == "ok"]
        failed = [m for m in mine if m.get("status") != "ok"]
        row["failure_rate"] = len(failed) / len(mine) if mine else math.nan
        row["statuses"] = ",".join(sorted({str(m.get("status")) for m in mine}))
        for n in names:
            vals = np.array(
                [m["rmse"][n] for m in ok if m.get("rmse") and m["rmse"].get(n) is not None],
                dtype=np.float64,
            )
            row[f"rmse_{n}_mean"] = float(np.mean(vals)) if len(vals) else None
            row[f"rmse_{n}_std"] = float(np.std(vals)) if len(vals) else None
        if failed:
            msgs = list(dict.fromkeys(str(m.get("message", "")) for m in failed))
            row["failures"] = "; ".join(msgs)[:300]
        rows.append(row)
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys and k != "failures":
                keys.append(k)

    def cell(v: Any) -> str:
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.3e}" if v != 0 and (abs(v) < 1e-2 or abs(v) >= 1e4) else f"{v:.3g}"
        return str(v)

    table = [keys] + [[cell(r.get(k)) for k in keys] for r in rows]
    widths = [max(len(row[i]) for row in table) for i in range(len(keys))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) for row in table]
    return "\n".join(lines)


def _run_local(
    sweep_file: SweepFile,
    jobs: list[Job],
    out_dir: str,
    n: int,
    stop: StopFlag,
    bar: Any,
    backend: str,
) -> list[dict[str, Any] | None]:
    """The runs on `n` local processes, in job order; None for a run the stop prevented."""
    calls = [(sweep_file.raw, str(sweep_file.path), j.overrides, out_dir, backend) for j in jobs]
    done = (lambda: bar.update(1)) if bar is not None else None
    results = run_all(run_job, calls, jobs=n, stop=stop, done=done)
    return [
        {"status": "error", "message": died(r), FAULT: True} if isinstance(r, BaseException) else r
        for r in results
    ]


def plural(n: int, word: str, words: str | None = None) -> str:
    """'1 run', '6 runs'."""
    return f"{n} {word if n == 1 else words or word + 's'}"


def _run_ray(
    sweep_file: SweepFile,
    jobs: list[Job],
    out_dir: str,
    n: int,
    address: str | None,
    bar: Any,
    backend: str,
) -> list[dict[str, Any] | None]:
    source = str(sweep_file.path)
    calls = [(sweep_file.raw, source, j.overrides, out_dir, backend) for j in jobs]
    done = (lambda: bar.update(1)) if bar is not None else None
    results = ray_map(run_job, calls, workers=n, address=address, done=done)
    return [
        {"status": "error", "message": died(r), FAULT: True} if isinstance(r, Exception) else r
        for r in results
    ]


def sweep(
    *,
    scenario: Path,
    grids: list[str],
    overrides: list[str],
    seeds: int | None,
    jobs: int,
    pool: str,
    backend: str = "auto",
    address: str | None,
    out_dir: Path,
    progress: bool = False,
    stop: StopFlag | None = None,
) -> tuple[list[dict[str, Any]], list[Job], list[dict[str, Any] | None]]:
    """Run a sweep; returns (table rows, jobs, per-run metrics in job order).

    A run that `stop` prevented or interrupted before it ended is None in the metrics, and
    the rows are then empty (no table of a sweep that did not finish).
    """
    stop = stop if stop is not None else StopFlag()
    sweep_file = read_sweep_file(scenario)
    seeds = seeds if seeds is not None else sweep_file.seeds or 1
    if seeds < 1:
        raise ScenarioError("--seeds must be at least 1")
    axes = merge_axes(sweep_file.axes, command_line_axes(grids))
    cells = cells_of(axes)
    if not cells:
        raise ScenarioError(
            f"{scenario}: no grid: the file declares no `grid:` and no --grid was given "
            "(e.g. --grid controller.rho=5,10,20)"
        )
    # validates the file and the --set overrides up front
    base = load_cell(sweep_file.raw, str(scenario), overrides)
    runs = len(cells) * seeds
    workers = worker_count(jobs, runs)
    checked = PlantCache()
    for c in cells:  # validate every cell before running any
        scn = load_cell(sweep_file.raw, str(scenario), [*overrides, *cell_overrides(c)])
        if "plugin" in (scn.controller.kind, scn.estimator.kind):
            # A plugin is imported and built here too: a factory that does not import,
            # raises on this cell's params or does not conform stops the sweep (exit 2).
            from unimoto.harness.build import build
            from unimoto.models.errors import EstimatorError

            try:
                build(scn, checked, source=str(scenario))
            except (ValueError, EstimatorError) as exc:
                raise ScenarioError(f"{scenario}: {exc}") from None
    # Workers (a process pool, Ray workers) may not share this process's working directory.
    sweep_file = SweepFile(scenario.resolve(), sweep_file.raw, axes, seeds)
    out_dir = out_dir.resolve()
    job_list = make_jobs(base.name or scenario.stem, base.seed, cells, seeds)
    job_list = [Job(j.cell, j.seed, j.name, (*overrides, *j.overrides)) for j in job_list]
    out_dir.mkdir(parents=True, exist_ok=True)
    where = (
        f"{plural(workers, 'Ray task')} at a time"
        if pool == "ray"
        else plural(workers, "process", "processes")
    )
    print(
        f"sweep {base.name or scenario.stem}: {plural(len(cells), 'cell')} x "
        f"{plural(seeds, 'seed')} = {plural(runs, 'run')} on {where}",
        file=sys.stderr,
        flush=True,
    )
    bar = None
    if progress:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked

        bar = tqdm(total=len(job_list), unit="run", leave=False)
    try:
        if pool == "ray":
            results = _run_ray(sweep_file, job_list, str(out_dir), workers, address, bar, backend)
        else:
            results = _run_local(sweep_file, job_list, str(out_dir), workers, stop, bar, backend)
    finally:
        if bar is not None:
            bar.close()
    finished = [r for r in results if r is not None and r.get("status") != "interrupted"]
    if stop.signum is not None or len(finished) < len(results):
        return [], job_list, results
    return aggregate(cells, job_list, finished), job_list, results


def write_table(rows: list[dict[str, Any]], out_dir: Path, stem: str) -> tuple[Path, Path]:
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow({k: short(v) if isinstance(v, list | dict) else v for k, v in r.items()})
    csv_path, json_path = out_dir / f"{stem}.csv", out_dir / f"{stem}.json"
    for path, text in ((csv_path, buf.getvalue()), (json_path, json.dumps(rows, indent=2) + "\n")):
        try:
            write_text_atomic(path, text)
        except OSError as exc:  # a full disk: the file is not there, never half-written
            why = exc.strerror or str(exc)
            raise UnimotoError(f"{path}: the sweep's table not written: {why}") from None
    return csv_path, json_path


def run_sweep(
    *,
    scenario: Path,
    grids: list[str],
    overrides: list[str],
    seeds: int | None,
    jobs: int,
    pool: str,
    backend: str = "auto",
    address: str | None,
    out_dir: Path,
    progress: bool,
) -> int:
    """The `sweep` command: 0 when every run was made, 1 when some could not be (status
    error), 128 + the signal when SIGINT or SIGTERM stopped it."""
    with stop_on_signals() as stop:
        rows, jobs_run, results = sweep(
            scenario=scenario,
            grids=grids,
            overrides=overrides,
            seeds=seeds,
            jobs=jobs,
            pool=pool,
            backend=backend,
            address=address,
            out_dir=out_dir,
            progress=progress,
            stop=stop,
        )
    if stop.signum is not None or not rows:
        made = sum(1 for r in results if r is not None and r.get("status") != "interrupted")
        name = signal.Signals(stop.signum).name if stop.signum is not None else "a signal"
        print(
            f"unimoto: sweep interrupted by {name}: {made} of {len(jobs_run)} runs finished "
            f"(their files in {out_dir} are whole); no table written",
            file=sys.stderr,
        )
        return 128 + (stop.signum or signal.SIGTERM)
    print(format_table(rows))
    for r in rows:
        if r.get("failures"):
            label = ", ".join(f"{k}={short(r[k])}" for k in list(r)[: list(r).index("runs")])
            print(f"failed in [{label or 'base'}]: {r['failures']}"[:400])
    csv_path, json_path = write_table(rows, out_dir, f"sweep_{scenario.stem}")
    print(f"table: {csv_path} and {json_path}")
    errors = [r for r in results if r is not None and r.get(FAULT)]
    if errors:
        first = (str(errors[0].get("message", "")).splitlines() or [""])[0][:200]
        print(
            f"unimoto: {len(errors)} of {len(results)} sweep runs could not be made "
            f"(status error; first: {first})",
            file=sys.stderr,
        )
        return 1
    return 0
