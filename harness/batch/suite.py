"""The regression suite: run scenarios, compare their RMSE with a JSON baseline.

Baseline file (float64 figures, never .rrd):

    {
      "tolerance": {"rtol": 0.1, "atol": 1e-05},
      "scenarios": {
        "unicycle_circle": {
          "status": "ok",
          "rmse": {"x": ..., "y": ..., "theta": ...},
          "estimation_rmse": {...},                      # when an estimator runs
          "tolerance": {"rtol": 0.2, "per_state": {"theta": {"atol": 1e-4}}},  # optional
          "compare": "status",      # optional: hold only the status (a run meant to fail)
          "ceiling": {"x": 3.6e-3}  # optional: an absolute bar on rmse (a paper's table)
        }
      }
    }

A figure regresses when it exceeds baseline * (1 + rtol) + atol; a status that
differs from the baseline's is a regression too, and so is a scenario with no
baseline entry. A figure above its hand-set ceiling fails whatever the baseline says: the
ceiling holds a claim (for example the seed's Table 7.3) that a slow drift of the baseline,
each step within rtol, must not wear away. Only `--update` rewrites the file (keeping
hand-set tolerances, compare and ceilings).

A scenario that cannot be loaded or built has status `error`: that is a regression
whatever the baseline says, a baseline entry whose status is `error` is one too, and
`--update` refuses to write while any scenario has it (the file stays byte-identical).
Two scenario files whose runs share a name (and so their output files) are an error.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from concurrent.futures import as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from unimoto.harness.batch.workers import process_pool, worker_plants
from unimoto.harness.output.atomic import write_text_atomic
from unimoto.harness.plants.cache import PlantCache
from unimoto.models.errors import ScenarioError

DEFAULT_RTOL = 0.10
DEFAULT_ATOL = 1e-5
# The figure groups held against the baseline (docs/metrics.md, "What the suite compares").
COMPARED = ("rmse", "estimation_rmse", "path_rmse", "consistency", "attenuation")
# Their prefixes in the printed table.
_LABEL = {"rmse": "", "estimation_rmse": "est.", "path_rmse": "path.", "consistency": "cons.",
          "attenuation": "att."}  # fmt: skip


def find_scenarios(paths: Iterable[Path]) -> list[Path]:
    """Scenario files: the given files, and the *.yaml directly inside given folders."""
    found: list[Path] = []
    for p in paths:
        if p.is_dir():
            found.extend(sorted(p.glob("*.yaml")))
        elif p.is_file():
            found.append(p)
        else:
            raise ScenarioError(f"{p}: no such file or folder")
    return found


def check_jobs(jobs: int) -> int:
    """`jobs` if it is at least 1, else ScenarioError."""
    if jobs < 1:
        raise ScenarioError(f"--jobs {jobs}: must be at least 1")
    return jobs


def run_names(files: list[Path]) -> tuple[dict[Path, str], dict[Path, str]]:
    """(each file's run name, the load error of each file that does not load).

    The run name is the file's `name:`, else its stem (a file that does not load keeps its
    stem). Two files with one run name are a ScenarioError: they would write the same files.
    """
    from unimoto.harness.scenario import load

    names: dict[Path, str] = {}
    errors: dict[Path, str] = {}
    for f in files:
        try:
            names[f] = load(f).name or f.stem
        except ScenarioError as exc:
            names[f], errors[f] = f.stem, str(exc)
    first: dict[str, Path] = {}
    for f, name in names.items():
        if name in first:
            raise ScenarioError(
                f"{f}: its run name {name!r} is also that of {first[name]} "
                "(each scenario of a suite needs its own name: its output files)"
            )
        first[name] = f
    return names, errors


def refuse_update(results: dict[str, dict[str, Any]], baseline: Path) -> None:
    """ScenarioError when a scenario could not run (status error): the baseline stays as it is.

    Called before the runs with the load errors, and after them with every result (a
    scenario that loads may still fail to build).
    """
    failed = sorted(n for n, m in results.items() if m.get("status") == "error")
    if failed:
        first = results[failed[0]].get("message", "")
        raise ScenarioError(
            f"{baseline}: not updated: {len(failed)} scenario"
            f"{' could' if len(failed) == 1 else 's could'} not be loaded or built "
            f"({', '.join(failed)}); first: {first}"
        )


def run_one(path: str, out_dir: str, plants: PlantCache | None = None) -> dict[str, Any]:
    """Run one scenario file (here, or in a worker process, which keeps its own plants);
    never raises for a bad scenario."""
    from unimoto.harness.run import run
    from unimoto.harness.scenario import load

    try:
        scn = load(path)
        plants = plants if plants is not None else worker_plants()
        return run(scenario=scn, out_dir=Path(out_dir), source=path, plants=plants).metrics
    except ScenarioError as exc:
        return {"scenario": Path(path).stem, "status": "error", "message": str(exc)}


@dataclass(frozen=True)
class Finding:
    scenario: str
    kind: str  # "rmse" | "estimation_rmse" | "ceiling" | "status" | "missing" | "error"
    key: str
    value: float | str | None
    baseline: float | str | None
    limit: float | None

    def line(self) -> str:
        if self.kind == "error":
            where = "the run" if self.value == "error" else "the baseline entry"
            return f"{self.scenario}: {where} has status error (a failure, never a result)"
        if self.kind == "status":
            return f"{self.scenario}: status {self.value} (baseline {self.baseline})"
        if self.kind == "missing":
            return f"{self.scenario}: no baseline entry (run `unimoto suite --update`)"
        if self.kind == "ceiling":
            return (
                f"{self.scenario}: rmse.{self.key} = {_num(self.value)} exceeds "
                f"its ceiling {_num(self.limit)}"
            )
        return (
            f"{self.scenario}: {self.kind}.{self.key} = {_num(self.value)} exceeds "
            f"{_num(self.limit)} (baseline {_num(self.baseline)})"
        )


def _num(v: Any) -> str:
    return "-" if v is None else f"{v:.4e}" if isinstance(v, float) else str(v)


def _tolerance(base: dict[str, Any], entry: dict[str, Any], state: str) -> tuple[float, float]:
    glob = base.get("tolerance", {})
    rtol = float(glob.get("rtol", DEFAULT_RTOL))
    atol = float(glob.get("atol", DEFAULT_ATOL))
    tol = entry.get("tolerance", {})
    rtol = float(tol.get("rtol", rtol))
    atol = float(tol.get("atol", atol))
    per = tol.get("per_state", {}).get(state, {})
    return float(per.get("rtol", rtol)), float(per.get("atol", atol))


def compare(results: dict[str, dict[str, Any]], base: dict[str, Any]) -> list[Finding]:
    """Every regression of `results` against the baseline tree."""
    findings: list[Finding] = []
    entries = base.get("scenarios", {})
    for name, m in sorted(results.items()):
        entry = entries.get(name)
        if m.get("status") == "error" or (entry or {}).get("status") == "error":
            findings.append(
                Finding(name, "error", "", m.get("status"), (entry or {}).get("status"), None)
            )
            continue
        if entry is None:
            findings.append(Finding(name, "missing", "", None, None, None))
            continue
        if m.get("status") != entry.get("status"):
            findings.append(Finding(name, "status", "", m.get("status"), entry.get("status"), None))
        if entry.get("compare") == "status":
            continue  # a run meant to fail: only its status is held (its RMSE is chaotic)
        for kind in COMPARED:
            for state, ref in (entry.get(kind) or {}).items():
                if ref is None:
                    continue
                value = (m.get(kind) or {}).get(state)
                rtol, atol = _tolerance(base, entry, state)
                limit = float(ref) * (1.0 + rtol) + atol
                if value is None or not math.isfinite(value) or value > limit:
                    findings.append(Finding(name, kind, state, value, float(ref), limit))
        for state, bar in (entry.get("ceiling") or {}).items():
            value = (m.get("rmse") or {}).get(state)
            if value is None or not math.isfinite(value) or value > float(bar):
                findings.append(Finding(name, "ceiling", state, value, None, float(bar)))
    return findings


def updated_baseline(results: dict[str, dict[str, Any]], base: dict[str, Any]) -> dict[str, Any]:
    """The baseline with the entries of `results` rewritten (others kept as they were),
    keeping global and per-scenario tolerances."""
    old = base.get("scenarios", {})
    out: dict[str, Any] = {
        "tolerance": base.get("tolerance", {"rtol": DEFAULT_RTOL, "atol": DEFAULT_ATOL}),
        "scenarios": dict(old),
    }
    for name, m in sorted(results.items()):
        entry: dict[str, Any] = {"status": m.get("status")}
        for kind in COMPARED:
            if kind in m:
                entry[kind] = m[kind]
        if m.get("plugins"):
            entry["plugins"] = plugin_names(m)
        for key in ("tolerance", "compare", "ceiling"):
            if key in old.get(name, {}):
                entry[key] = old[name][key]
        out["scenarios"][name] = entry
    out["scenarios"] = dict(sorted(out["scenarios"].items()))
    return with_provenance(out, results)


def with_provenance(tree: dict[str, Any], results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The baseline tree with the runs' ENVIRONMENT fingerprint and each rewritten
    entry's scenario hash (harness/batch/exactness.py)."""
    from unimoto.harness.batch.exactness import baseline_provenance

    env, hashes = baseline_provenance(results)
    if env is not None:
        tree = {"fingerprint": env, **{k: v for k, v in tree.items() if k != "fingerprint"}}
    for name, h in hashes.items():
        if name in tree["scenarios"]:
            tree["scenarios"][name]["scenario_sha256"] = h
    return tree


def plugin_names(m: dict[str, Any]) -> dict[str, Any]:
    """Each plugin of a run's metrics by its factory (or object) and params: what the
    baseline records of it, so that the figure it holds names the method that gave it."""
    keep = ("factory", "object", "params")
    return {
        role: {k: rec[k] for k in keep if k in rec} for role, rec in m.get("plugins", {}).items()
    }


def read_baseline(path: Path, *, required: bool) -> dict[str, Any]:
    if not path.exists():
        if required:
            raise ScenarioError(f"{path}: baseline file not found (create it with --update)")
        return {}
    try:
        tree = json.loads(path.read_text())
    except ValueError as exc:
        raise ScenarioError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(tree, dict) or not isinstance(tree.get("scenarios", {}), dict):
        raise ScenarioError(f"{path}: scenarios: expected a mapping of scenario names")
    return tree


def print_table(results: dict[str, dict[str, Any]], base: dict[str, Any]) -> None:
    entries = base.get("scenarios", {})
    rows = [("scenario", "status", "figure", "value", "baseline", "change")]
    for name, m in sorted(results.items()):
        entry = entries.get(name, {})
        first = True
        for kind in COMPARED:
            for state, value in (m.get(kind) or {}).items():
                ref = (entry.get(kind) or {}).get(state)
                change = "-"
                if ref and value is not None:
                    change = f"{100.0 * (value - ref) / ref:+.1f}%"
                label = f"{_LABEL.get(kind, kind + '.')}{state}"
                rows.append(
                    (
                        name if first else "",
                        str(m.get("status")) if first else "",
                        label,
                        _num(value),
                        _num(ref),
                        change,
                    )
                )
                first = False
        if first:
            rows.append((name, str(m.get("status")), "-", "-", "-", str(m.get("message", ""))))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    for name, m in sorted(results.items()):
        for role, rec in plugin_names(m).items():
            params = ", ".join(f"{k}={v}" for k, v in (rec.get("params") or {}).items())
            label = rec.get("factory") or rec.get("object")
            print(f"{name}: {role} plugin {label}" + (f" ({params})" if params else ""))


def run_suite(
    *,
    paths: list[Path],
    baseline: Path,
    update: bool,
    jobs: int,
    out_dir: Path,
    progress: bool,
) -> int:
    check_jobs(jobs)
    files = find_scenarios(paths)
    if not files:
        raise ScenarioError(f"{', '.join(map(str, paths))}: no scenario files found")
    names, load_errors = run_names(files)
    base = read_baseline(baseline, required=not update)
    if update:
        refuse_update(
            {names[f]: {"status": "error", "message": e} for f, e in load_errors.items()},
            baseline,
        )
    results: dict[str, dict[str, Any]] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked

        bar = tqdm(total=len(files), unit="scenario", leave=False)
    if jobs <= 1:
        plants = PlantCache()
        for f in files:
            results[names[f]] = run_one(str(f), str(out_dir), plants)
            if bar is not None:
                bar.update(1)
    else:
        with process_pool(jobs) as pool:
            futures = {pool.submit(run_one, str(f), str(out_dir)): f for f in files}
            for fut in as_completed(futures):
                results[names[futures[fut]]] = fut.result()
                if bar is not None:
                    bar.update(1)
    if bar is not None:
        bar.close()
    print_table(results, base)
    if update:
        refuse_update(results, baseline)
        new = updated_baseline(results, base)
        write_text_atomic(baseline, json.dumps(new, indent=2, sort_keys=False) + "\n")
        print(f"baseline written: {baseline} ({len(results)} scenarios)")
        return 0
    lines = [f.line() for f in compare(results, base)] + exact_lines(results, base)
    for line in lines:
        print(f"REGRESSION {line}")
    print(
        f"{len(results)} scenarios, {len(lines)} regression"
        f"{'' if len(lines) == 1 else 's'} against {baseline}"
    )
    return 1 if lines else 0


def exact_lines(results: dict[str, dict[str, Any]], base: dict[str, Any]) -> list[str]:
    """Print whether the fingerprint matches the baseline's (and which fields differ) and
    which scenarios changed; return the regressions of the exact comparison."""
    from unimoto.harness.batch.exactness import (
        changed_scenario_lines,
        exact_findings,
        fingerprint_lines,
    )

    for line in fingerprint_lines(results, base) + changed_scenario_lines(results, base):
        print(line)
    return [f.line() for f in exact_findings(results, base, COMPARED)]
