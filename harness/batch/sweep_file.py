"""A sweep file: a scenario plus the sweep's own top-level keys, `grid` and `seeds`.

    grid:                        # the axes, in order: dotted scenario key -> its values
      plant.mass_scale: [1.0, 1.1, 1.2]
      estimator.kind: [hinf, none]
    seeds: 3                     # runs per cell: seed, seed + 1, ... (default 1)

The rest of the file is a scenario, validated like any (an unknown key is an error).
Any scenario file is a sweep file without a grid; `--grid` and `--seeds` on the command
line add to or override the file's (harness/batch/grid.py: merge_axes).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from unimoto.harness.batch.grid import Axis, as_float_12, check_key
from unimoto.models.errors import ScenarioError

SWEEP_KEYS = ("grid", "seeds")


@dataclass(frozen=True)
class SweepFile:
    path: Path
    raw: dict[str, Any]  # the scenario's YAML tree, without the sweep's keys
    axes: list[Axis]  # the file's grid, in file order (empty: none)
    seeds: int | None  # the file's seeds per cell (None: not given)


def _axes(grid: Any, path: Path) -> list[Axis]:
    if grid is None:
        return []
    if not isinstance(grid, dict):
        raise ScenarioError(
            f"{path}: grid: expected a mapping of dotted scenario keys to lists of values"
        )
    axes: list[Axis] = []
    for key, values in grid.items():
        where = f"{path}: grid.{key}"
        check_key(str(key) if isinstance(key, str) else "", where)
        if not isinstance(values, list) or not values:
            raise ScenarioError(f"{where}: expected a non-empty list of values, e.g. [5, 10, 20]")
        axes.append((key, tuple(as_float_12(v, v) if isinstance(v, str) else v for v in values)))
    return axes


def _seeds(seeds: Any, path: Path) -> int | None:
    if seeds is None:
        return None
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ScenarioError(f"{path}: seeds: expected a whole number of at least 1, got {seeds!r}")
    return seeds


def read_sweep_file(path: Path) -> SweepFile:
    """The scenario tree and the sweep keys of `path` (one-line ScenarioError if bad)."""
    from unimoto.harness.scenario import read_raw

    raw = read_raw(path)
    axes = _axes(raw.get("grid"), path)
    seeds = _seeds(raw.get("seeds"), path)
    scenario = {k: v for k, v in raw.items() if k not in SWEEP_KEYS}
    return SweepFile(path, scenario, axes, seeds)
