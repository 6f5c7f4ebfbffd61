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
import signal
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from unimoto.harness.batch import report
from unimoto.harness.batch.attribution import named
from unimoto.harness.batch.baseline import COMPARED, read_baseline
from unimoto.harness.batch.exactness import (
    ExactFinding,
    changed_scenario_lines,
    exact_findings,
    fingerprint_lines,
)
from unimoto.harness.batch.workers import run_all, stop_on_signals, worker_count, worker_plants
from unimoto.harness.loop import StopFlag
from unimoto.harness.output.atomic import write_text_atomic
from unimoto.harness.plants.cache import PlantCache
from unimoto.models.errors import ScenarioError, UnimotoError

DEFAULT_RTOL = 0.10
DEFAULT_ATOL = 1e-5
__all__ = ["COMPARED", "compare", "read_baseline", "run_suite", "updated_baseline"]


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


def run_one(
    path: str,
    out_dir: str,
    backend: str = "auto",
    plants: PlantCache | None = None,
    stop: StopFlag | None = None,
) -> dict[str, Any]:
    """Run one scenario file (here, or in a worker process, which keeps its own plants);
    never raises for a bad scenario. Its warnings name it (harness/batch/attribution.py)."""
    from unimoto.harness.run import run
    from unimoto.harness.scenario import load

    try:
        scn = load(path)
        plants = plants if plants is not None else worker_plants()
        with named(scn.name or Path(path).stem):
            out = run(
                scenario=scn,
                out_dir=Path(out_dir),
                source=path,
                plants=plants,
                stop=stop,
                backend=backend,  # type: ignore[arg-type]
            )
        return out.metrics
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
                f"{self.scenario}: rmse.{self.key} = {report.num(self.value)} exceeds "
                f"its ceiling {report.num(self.limit)}"
            )
        return (
            f"{self.scenario}: {self.kind}.{self.key} = {report.num(self.value)} exceeds "
            f"{report.num(self.limit)} (baseline {report.num(self.baseline)})"
        )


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


def print_plugins(results: dict[str, dict[str, Any]]) -> None:
    """A line per plugin of the runs: the method whose figures the baseline holds."""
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
    verbose: bool = False,
    backend: str = "auto",
) -> int:
    """The `suite` command (backend: of every run, models/kernel.py): 0 no regression (or
    the baseline written), 1 a regression or a baseline that could not be written,
    128 + the signal when SIGINT or SIGTERM stopped it (the runs in progress end
    `interrupted` with their files; nothing is compared)."""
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
    workers = worker_count(jobs, len(files))
    bar = None
    if progress:
        from tqdm import tqdm

        tqdm.monitor_interval = 0  # no monitor thread: worker processes are forked

        bar = tqdm(total=len(files), unit="scenario", leave=False)
    try:
        with stop_on_signals() as stop:
            calls = [(str(f), str(out_dir), backend) for f in files]
            done = (lambda: bar.update(1)) if bar is not None else None
            outs = run_all(run_one, calls, jobs=workers, stop=stop, done=done)
    finally:
        if bar is not None:
            bar.close()
    if stop.signum is not None:
        made = sum(1 for r in outs if isinstance(r, dict) and r.get("status") != "interrupted")
        print(
            f"unimoto: suite interrupted by {signal.Signals(stop.signum).name}: {made} of "
            f"{len(files)} scenarios finished (their files in {out_dir} are whole); nothing "
            "compared, the baseline not written",
            file=sys.stderr,
        )
        return 128 + stop.signum
    results = {names[f]: _result(f, r) for f, r in zip(files, outs, strict=True)}
    if verbose:
        print("\n".join(report.full_table(results, base)))
    if update:
        refuse_update(results, baseline)
        new = updated_baseline(results, base)
        text = json.dumps(new, indent=2, sort_keys=False) + "\n"
        try:
            write_text_atomic(baseline, text)
        except OSError as exc:  # a full disk: written to a temporary name, never in place
            raise UnimotoError(
                f"{baseline}: not updated, cannot write it ({exc.strerror or exc}); "
                "the file is as it was"
            ) from None
        print(report.status_line(results))
        print("\n".join(report.figure_lines(results, base, set())))
        print(f"baseline written: {baseline} ({len(results)} scenarios)")
        return 0
    findings = compare(results, base)
    print(report.status_line(results))
    exact = exact_lines(results, base, verbose=verbose)
    lines = [f.line() for f in findings] + [f.line() for f in exact]
    regressed = {(f.scenario, f.kind, f.key) for f in findings}
    regressed |= {(f.scenario, f.group, f.key) for f in exact}
    print("\n".join(report.figure_lines(results, base, regressed)))
    print_plugins(results)
    for line in lines:
        print(f"REGRESSION {line}")
    print(
        f"{len(results)} scenarios, {len(lines)} regression"
        f"{'' if len(lines) == 1 else 's'} against {baseline}"
    )
    return 1 if lines else 0


def _result(path: Path, out: Any) -> dict[str, Any]:
    """A run's metrics, or an error record for a run whose worker died."""
    if isinstance(out, dict):
        return out
    why = f"worker failed: {type(out).__name__}: {out}".splitlines()[0][:200]
    return {"scenario": path.stem, "status": "error", "message": why}


def exact_lines(
    results: dict[str, dict[str, Any]], base: dict[str, Any], *, verbose: bool = False
) -> list[ExactFinding]:
    """Print how figures are compared (the fingerprint, in plain words) and which scenarios
    changed since the baseline; return the regressions of the exact comparison."""
    changed = changed_scenario_lines(results, base)
    if not verbose:
        changed = report.changed_scenarios(changed)
    for line in fingerprint_lines(results, base, verbose=verbose) + changed:
        print(line)
    return exact_findings(results, base, COMPARED)
