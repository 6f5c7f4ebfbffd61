"""Exact comparison where the suite can promise it: runs whose fingerprint matches the
baseline's are bit-identical, so any change of a figure is a regression.

The baseline records the ENVIRONMENT fields of the fingerprint (harness/output/
provenance.py) under "fingerprint", and each entry the SHA-256 of its resolved scenario
under "scenario_sha256". A scenario is compared exactly when

  - every ENVIRONMENT field of the run equals the baseline's, and
  - its scenario hash equals the entry's;

then each baseline figure must be reproduced within a relative EXACT_RTOL (either
way: a figure that drops is as much a change as one that grows). Otherwise the
suite's usual tolerances and ceilings apply, and a line names the differing fields
(a differing fingerprint alone is not a regression).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from unimoto.harness.output.provenance import ENVIRONMENT_FIELDS, differing_fields

EXACT_RTOL = 1e-9


@dataclass(frozen=True)
class ExactFinding:
    """A figure of a scenario compared exactly that did not reproduce."""

    scenario: str
    group: str
    key: str
    value: float | None
    baseline: float

    def line(self) -> str:
        v = "-" if self.value is None else f"{self.value:.17g}"
        rel = (
            "-"
            if self.value is None or self.baseline == 0.0
            else f"{(self.value - self.baseline) / abs(self.baseline):+.3e}"
        )
        return (
            f"{self.scenario}: {self.group}.{self.key} = {v} differs from the baseline "
            f"{self.baseline:.17g} (relative {rel}; fingerprint matches: compared exactly)"
        )


def run_environment(results: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
    """The ENVIRONMENT fields of the runs (taken from the first run that has them)."""
    for m in results.values():
        fp = m.get("provenance")
        if isinstance(fp, dict):
            return {k: fp.get(k) for k in ENVIRONMENT_FIELDS}
    return None


# The fields that name the machine rather than the software.
_CPU_FIELDS = ("platform", "numpy_simd", "blas_kernel")
_TOLERANCES = "so figures are compared with the tolerances (rtol, atol), not exactly"


def fingerprint_lines(
    results: dict[str, dict[str, Any]], base: dict[str, Any], *, verbose: bool = False
) -> list[str]:
    """One line saying, in plain words, whether these runs were made with the software and
    the CPU kind of the baseline, and so whether figures are compared exactly or with the
    tolerances; `verbose` adds a line with both values of each field that differs."""
    env = run_environment(results)
    fp = base.get("fingerprint")
    if env is None:
        return [f"fingerprint: the runs record no software or CPU fingerprint, {_TOLERANCES}"]
    if not isinstance(fp, dict):
        return [
            "fingerprint: the baseline does not record the software and CPU it was made "
            f"with, {_TOLERANCES}"
        ]
    diff = differing_fields(env, fp)
    if not diff:
        return [
            "fingerprint: same software versions and CPU kind as the baseline, so results "
            f"repeat bit for bit: every figure must match exactly (relative {EXACT_RTOL:g})"
        ]
    cpu = [k for k in diff if k in _CPU_FIELDS]
    versions = [k for k in diff if k not in _CPU_FIELDS]
    made = []
    if cpu:
        made.append(f"on another CPU kind ({', '.join(cpu)} differ{'s' * (len(cpu) == 1)})")
    if versions:
        made.append(
            "with other versions of "
            + ", ".join(f"{k} ({fp.get(k)} there, {env.get(k)} here)" for k in versions)
        )
    lines = [
        f"fingerprint: the baseline was recorded {' and '.join(made)}; floating-point "
        f"results may differ in the last digits there, {_TOLERANCES}"
    ]
    if verbose:
        lines.append(
            "fingerprint fields: "
            + "; ".join(f"{k}: {fp.get(k)!r} -> {env.get(k)!r}" for k in diff)
        )
    return lines


def exact_scenarios(results: dict[str, dict[str, Any]], base: dict[str, Any]) -> set[str]:
    """Names of the scenarios compared exactly (module docstring)."""
    env = run_environment(results)
    fp = base.get("fingerprint")
    if env is None or not isinstance(fp, dict) or differing_fields(env, fp):
        return set()
    entries = base.get("scenarios", {})
    out = set()
    for name, m in results.items():
        entry = entries.get(name)
        if not entry or entry.get("compare") == "status":
            continue
        run_hash = (m.get("provenance") or {}).get("scenario_sha256")
        if run_hash is not None and run_hash == entry.get("scenario_sha256"):
            out.add(name)
    return out


def changed_scenario_lines(results: dict[str, dict[str, Any]], base: dict[str, Any]) -> list[str]:
    """A line for each scenario whose resolved scenario differs from the one the baseline
    was made with (compared with tolerances)."""
    entries = base.get("scenarios", {})
    lines = []
    for name, m in sorted(results.items()):
        entry = entries.get(name) or {}
        want = entry.get("scenario_sha256")
        have = (m.get("provenance") or {}).get("scenario_sha256")
        if want is not None and have is not None and want != have:
            lines.append(f"{name}: scenario changed since the baseline (hash); tolerances apply")
    return lines


def exact_findings(
    results: dict[str, dict[str, Any]], base: dict[str, Any], groups: Sequence[str]
) -> list[ExactFinding]:
    """Figures of the exactly compared scenarios that moved by more than EXACT_RTOL."""
    entries = base.get("scenarios", {})
    out: list[ExactFinding] = []
    for name in sorted(exact_scenarios(results, base)):
        entry, m = entries[name], results[name]
        for group in groups:
            for key, ref in (entry.get(group) or {}).items():
                if ref is None:
                    continue
                value = (m.get(group) or {}).get(key)
                ok = (
                    value is not None
                    and math.isfinite(value)
                    and abs(value - float(ref)) <= EXACT_RTOL * abs(float(ref))
                )
                if not ok:
                    out.append(ExactFinding(name, group, key, value, float(ref)))
    return out


def baseline_provenance(
    results: dict[str, dict[str, Any]],
) -> tuple[dict[str, Any] | None, dict[str, str]]:
    """(the fingerprint to record in a baseline written from `results`, each scenario's
    hash)."""
    hashes = {
        name: h
        for name, m in results.items()
        if (h := (m.get("provenance") or {}).get("scenario_sha256")) is not None
    }
    return run_environment(results), hashes
