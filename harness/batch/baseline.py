"""The suite's baseline file: read it and check every field before anything is compared.

A baseline that does not hold what the suite expects is bad input (ScenarioError: one
line naming the file and the field, exit 2), never a traceback and never a silent pass:
a NaN figure compares False against everything, so it would hide every regression of
its scenario, and a NaN rtol would do the same for the whole file. So every figure,
tolerance and ceiling must be a finite number (a figure may also be null: not held),
tolerances and ceilings must not be negative, and each entry holds only the keys below.
The layout is documented in harness/batch/suite.py.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from unimoto.models.errors import ScenarioError

# The figure groups held against the baseline (docs/metrics.md, "What the suite compares").
COMPARED = ("rmse", "estimation_rmse", "path_rmse", "consistency", "attenuation")
_TOP_KEYS = ("fingerprint", "tolerance", "scenarios")
_ENTRY_KEYS = ("status", "compare", "ceiling", "tolerance", "scenario_sha256", "plugins")
_TOL_KEYS = ("rtol", "atol")


class _Bad(Exception):
    """A field of the baseline that is wrong: where (dotted) and why."""

    def __init__(self, where: str, why: str) -> None:
        super().__init__(f"{where}: {why}")


def _number(v: Any, where: str, *, negative: bool) -> None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _Bad(where, f"{json.dumps(v)[:40]} is not a number")
    if not math.isfinite(v):
        raise _Bad(where, f"{v} is not a finite number (it would hide every regression)")
    if v < 0 and not negative:
        raise _Bad(where, f"{v} is negative")


def _mapping(v: Any, where: str, keys: tuple[str, ...] | None = None) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise _Bad(where, f"expected a mapping, got {json.dumps(v)[:40]}")
    for k in v:
        if keys is not None and k not in keys:
            raise _Bad(f"{where}.{k}" if where else k, f"unknown key (known: {', '.join(keys)})")
    return v


def _tolerance(v: Any, where: str, *, per_state: bool) -> None:
    keys = (*_TOL_KEYS, "per_state") if per_state else _TOL_KEYS
    tol = _mapping(v, where, keys)
    for k in _TOL_KEYS:
        if k in tol:
            _number(tol[k], f"{where}.{k}", negative=False)
    if "per_state" in tol:
        for state, sub in _mapping(tol["per_state"], f"{where}.per_state").items():
            _tolerance(sub, f"{where}.per_state.{state}", per_state=False)


def _entry(v: Any, where: str) -> None:
    entry = _mapping(v, where, (*_ENTRY_KEYS, *COMPARED))
    if not isinstance(entry.get("status"), str):
        raise _Bad(f"{where}.status", 'expected a status such as "ok"')
    if "compare" in entry and entry["compare"] != "status":
        raise _Bad(f"{where}.compare", f'{json.dumps(entry["compare"])[:40]} is not "status"')
    for group in COMPARED:
        for state, ref in _mapping(entry.get(group, {}), f"{where}.{group}").items():
            if ref is not None:
                _number(ref, f"{where}.{group}.{state}", negative=True)
    for state, bar in _mapping(entry.get("ceiling", {}), f"{where}.ceiling").items():
        _number(bar, f"{where}.ceiling.{state}", negative=False)
    if "tolerance" in entry:
        _tolerance(entry["tolerance"], f"{where}.tolerance", per_state=True)
    if "scenario_sha256" in entry and not isinstance(entry["scenario_sha256"], str):
        raise _Bad(f"{where}.scenario_sha256", "expected a hex string")
    if "plugins" in entry:
        _mapping(entry["plugins"], f"{where}.plugins")


def check_baseline(tree: Any) -> dict[str, Any]:
    """`tree` if it is a well-formed baseline, else _Bad naming the field."""
    top = _mapping(tree, "", _TOP_KEYS)
    if "fingerprint" in top:
        _mapping(top["fingerprint"], "fingerprint")
    if "tolerance" in top:
        _tolerance(top["tolerance"], "tolerance", per_state=False)
    for name, entry in _mapping(top.get("scenarios", {}), "scenarios").items():
        _entry(entry, f"scenarios.{name}")
    return top


def read_baseline(path: Path, *, required: bool) -> dict[str, Any]:
    """The checked baseline tree of `path` ({} when it does not exist and is not required)."""
    if not path.exists():
        if required:
            raise ScenarioError(f"{path}: baseline file not found (create it with --update)")
        return {}
    try:
        tree = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read ({exc.strerror or exc})") from None
    except ValueError as exc:  # JSON, or not UTF-8
        raise ScenarioError(f"{path}: not valid JSON ({str(exc).splitlines()[0]})") from None
    if not isinstance(tree, dict):
        raise ScenarioError(f"{path}: expected a JSON object with a scenarios mapping")
    if "scenarios" not in tree:  # {} or another tool's JSON: every figure would be "missing"
        raise ScenarioError(
            f"{path}: scenarios: missing (a baseline is a JSON object with a scenarios "
            "mapping; a new one is written by --update where no file is)"
        )
    try:
        return check_baseline(tree)
    except _Bad as exc:
        raise ScenarioError(f"{path}: {exc}") from None
