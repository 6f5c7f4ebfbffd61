"""Sweeps: the cartesian product of grids times N seeds of one scenario.

Each run is a normal run (its own .json, .npz and .rrd under the sweep's folder).
The result is a table, one row per grid cell: mean and standard deviation of
each RMSE over the seeds whose run is ok, and the failure rate (runs whose status
is not ok; a failed run's RMSE covers only the time before it stopped).
It is printed, and written as CSV and JSON. A failing run is recorded and the
sweep goes on. Results are sorted by cell and seed before aggregation, so the
table does not depend on the backend or on the number of jobs.

Backends: `local` (a process pool; each worker keeps its compiled MuJoCo model
between runs) and `ray` (Ray tasks on an existing cluster or a local one; the
optional extra `pip install 'unimoto[ray]'`).
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from unimoto.harness.batch.workers import process_pool, worker_plants
from unimoto.harness.output.atomic import write_text_atomic
from unimoto.harness.plants.cache import PlantCache
from unimoto.models.errors import ScenarioError


@dataclass(frozen=True)
class Cell:
    """One grid cell: the overrides that define it, in grid order."""

    overrides: tuple[tuple[str, Any], ...]

    @property
    def label(self) -> str:
        return ",".join(f"{k}={_short(v)}" for k, v in self.overrides) or "base"


@dataclass(frozen=True)
class Job:
    cell: int
    seed: int
    name: str
    overrides: tuple[str, ...]


def _short(v: Any) -> str:
    """A value as shown in labels and tables (not for parsing back)."""
    return json.dumps(v, separators=(",", ":")) if isinstance(v, list | dict) else str(v)


def _yaml_text(v: Any) -> str:
    """A value as YAML text that reads back as the same value (an override's right side).

    str() would not round-trip: the string 'on' would come back as a boolean and the
    float 1e-05 as a string (PyYAML reads YAML 1.1, whose floats need a dot).
    """
    text = yaml.safe_dump(v, default_flow_style=True, width=10**9).strip()
    return text.removesuffix("...").strip()


# YAML 1.2 / JSON floats that PyYAML (YAML 1.1) reads as strings: 1e-5, 2E3.
_FLOAT_12 = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)[eE][-+]?[0-9]+")
# Keys the sweep sets per run itself: a grid over them would be overwritten.
_RESERVED = {
    "seed": "use --seeds N (and --set seed=S for the first seed)",
    "name": "runs are named by the sweep",
}


def split_values(text: str) -> list[str]:
    """Split 'a,b,[1,2],c' on the commas that are outside brackets."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return [v.strip() for v in out if v.strip()]


def parse_grid(text: str) -> tuple[str, list[Any]]:
    """'plant.mass_scale=1.0,1.1' -> ('plant.mass_scale', [1.0, 1.1])."""
    if "=" not in text:
        raise ScenarioError(f"--grid {text!r}: expected KEY=V1,V2,...")
    key, raw = text.split("=", 1)
    key = key.strip()
    values = []
    for v in split_values(raw):
        try:
            value = yaml.safe_load(v)
        except yaml.YAMLError:
            raise ScenarioError(f"--grid {key}: value {v!r} is not valid YAML") from None
        if isinstance(value, str) and _FLOAT_12.fullmatch(v):
            value = float(v)
        values.append(value)
    if not key or not values:
        raise ScenarioError(f"--grid {text!r}: needs a key and at least one value")
    if key in _RESERVED:
        raise ScenarioError(f"--grid {key}: not a grid key ({_RESERVED[key]})")
    return key, values


def make_cells(grids: list[str]) -> list[Cell]:
    parsed = [parse_grid(g) for g in grids]
    keys = [k for k, _ in parsed]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise ScenarioError(
            f"--grid {twice[0]}: the key is given twice (give all values in one --grid)"
        )
    return [
        Cell(tuple(zip(keys, combo, strict=True)))
        for combo in itertools.product(*(vals for _, vals in parsed))
    ]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", text).strip("_")[:120]


def _cell_slug(label: str) -> str:
    """The label as a file-name part; a label that had to be altered or cut gets a hash,
    so that two cells never share a run name (and a file)."""
    slug = _slug(label)
    if slug == label and len(slug) <= 80:
        return slug
    return f"{slug[:70]}-{hashlib.sha1(label.encode()).hexdigest()[:8]}"


def cell_overrides(cell: Cell) -> tuple[str, ...]:
    """The cell as --set overrides."""
    return tuple(f"{k}={_yaml_text(v)}" for k, v in cell.overrides)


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
                    (*cell_overrides(cell), f"seed={seed}", f"name={_yaml_text(name)}"),
                )
            )
    return jobs


def run_job(
    scenario: str, overrides: tuple[str, ...], out_dir: str, plants: PlantCache | None = None
) -> dict[str, Any]:
    """One run of a sweep (here, or in a worker, which keeps its own plants); a failure of
    any kind is returned, not raised."""
    from unimoto.harness.run import run
    from unimoto.harness.scenario import load

    try:
        scn = load(scenario, list(overrides))
        plants = plants if plants is not None else worker_plants()
        return run(scenario=scn, out_dir=Path(out_dir), source=scenario, plants=plants).metrics
    except Exception as exc:  # a cell that cannot run is a failed cell, not a failed sweep
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}"}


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


def _run_local(scenario: str, jobs: list[Job], out_dir: str, n: int, bar: Any) -> list[dict]:
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    if n <= 1:
        plants = PlantCache()
        for i, j in enumerate(jobs):
            results[i] = run_job(scenario, j.overrides, out_dir, plants)
            if bar is not None:
                bar.update(1)
    else:
        workers = min(n, len(jobs))
        with process_pool(workers) as pool:
            futs = {
                pool.submit(run_job, scenario, j.overrides, out_dir): i for i, j in enumerate(jobs)
            }
            from concurrent.futures import as_completed

            for fut in as_completed(futs):
                try:
                    results[futs[fut]] = fut.result()
                except Exception as exc:  # a worker that died (e.g. a crash in native code)
                    results[futs[fut]] = {"status": "error", "message": _died(exc)}
                if bar is not None:
                    bar.update(1)
    return [r if r is not None else {"status": "error"} for r in results]


def _died(exc: BaseException) -> str:
    return f"worker failed: {type(exc).__name__}: {exc}".splitlines()[0][:200]


def _run_ray(
    scenario: str, jobs: list[Job], out_dir: str, n: int, address: str | None, bar: Any
) -> list[dict]:
    try:
        import ray
    except ImportError:
        raise ScenarioError(
            "--backend ray: Ray is not installed (pip install 'unimoto[ray]')"
        ) from None
    started = False
    if not ray.is_initialized():
        import logging

        if address:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        else:
            ray.init(
                num_cpus=max(1, n),
                include_dashboard=False,
                log_to_driver=False,
                logging_level=logging.WARNING,
            )
        started = True
    try:
        task = ray.remote(num_cpus=1)(run_job)
        refs = [task.remote(scenario, j.overrides, out_dir) for j in jobs]
        index = {r: i for i, r in enumerate(refs)}
        results: list[dict[str, Any] | None] = [None] * len(jobs)
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                try:
                    results[index[r]] = ray.get(r)
                except Exception as exc:  # the task's worker died
                    results[index[r]] = {"status": "error", "message": _died(exc)}
                if bar is not None:
                    bar.update(1)
        return [r if r is not None else {"status": "error"} for r in results]
    finally:
        if started:
            ray.shutdown()


def sweep(
    *,
    scenario: Path,
    grids: list[str],
    overrides: list[str],
    seeds: int,
    jobs: int,
    backend: str,
    address: str | None,
    out_dir: Path,
    progress: bool = False,
) -> tuple[list[dict[str, Any]], list[Job], list[dict[str, Any]]]:
    """Run a sweep; returns (table rows, jobs, per-run metrics in job order)."""
    from unimoto.harness.scenario import load

    if seeds < 1:
        raise ScenarioError("--seeds must be at least 1")
    base = load(scenario, overrides)  # validates the file and the --set overrides up front
    cells = make_cells(grids)
    checked = PlantCache()
    for c in cells:  # validate every cell before running any
        scn = load(scenario, [*overrides, *cell_overrides(c)])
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
    scenario, out_dir = scenario.resolve(), out_dir.resolve()
    job_list = make_jobs(base.name or scenario.stem, base.seed, cells, seeds)
    job_list = [Job(j.cell, j.seed, j.name, (*overrides, *j.overrides)) for j in job_list]
    out_dir.mkdir(parents=True, exist_ok=True)
    bar = None
    if progress:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked

        bar = tqdm(total=len(job_list), unit="run", leave=False)
    try:
        if backend == "ray":
            results = _run_ray(str(scenario), job_list, str(out_dir), jobs, address, bar)
        else:
            results = _run_local(str(scenario), job_list, str(out_dir), jobs, bar)
    finally:
        if bar is not None:
            bar.close()
    return aggregate(cells, job_list, results), job_list, results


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
        w.writerow({k: _short(v) if isinstance(v, list | dict) else v for k, v in r.items()})
    csv_path, json_path = out_dir / f"{stem}.csv", out_dir / f"{stem}.json"
    for path, text in ((csv_path, buf.getvalue()), (json_path, json.dumps(rows, indent=2) + "\n")):
        write_text_atomic(path, text)
    return csv_path, json_path


def run_sweep(
    *,
    scenario: Path,
    grids: list[str],
    overrides: list[str],
    seeds: int,
    jobs: int,
    backend: str,
    address: str | None,
    out_dir: Path,
    progress: bool,
) -> int:
    rows, _, _ = sweep(
        scenario=scenario,
        grids=grids,
        overrides=overrides,
        seeds=seeds,
        jobs=jobs,
        backend=backend,
        address=address,
        out_dir=out_dir,
        progress=progress,
    )
    print(format_table(rows))
    for r in rows:
        if r.get("failures"):
            label = ", ".join(f"{k}={_short(r[k])}" for k in list(r)[: list(r).index("runs")])
            print(f"failed in [{label or 'base'}]: {r['failures']}"[:400])
    csv_path, json_path = write_table(rows, out_dir, f"sweep_{scenario.stem}")
    print(f"table: {csv_path} and {json_path}")
    return 0
