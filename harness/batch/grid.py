"""The grid of a sweep: its axes (a dotted scenario key and the values it takes) and cells.

Axes come from a sweep file's `grid:` key (harness/batch/sweep_file.py) and from
`--grid KEY=V1,V2,...` on the command line; a command-line axis replaces the file's axis
of the same key, in its place, or is added after the file's axes. The cells are the
cartesian product of the axes, in axis order.
"""

from __future__ import annotations

import itertools
import json
import re
from dataclasses import dataclass
from typing import Any

import yaml

from unimoto.models.errors import ScenarioError

Axis = tuple[str, tuple[Any, ...]]

# YAML 1.2 / JSON floats that PyYAML (YAML 1.1) reads as strings: 1e-5, 2E3.
_FLOAT_12 = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)[eE][-+]?[0-9]+")
# Keys the sweep sets per run itself: a grid over them would be overwritten.
RESERVED = {
    "seed": "use --seeds N or the file's `seeds:` (and --set seed=S for the first seed)",
    "name": "runs are named by the sweep",
}


@dataclass(frozen=True)
class Cell:
    """One grid cell: the overrides that define it, in grid order."""

    overrides: tuple[tuple[str, Any], ...]

    @property
    def label(self) -> str:
        return ",".join(f"{k}={short(v)}" for k, v in self.overrides) or "base"


def short(v: Any) -> str:
    """A value as shown in labels and tables (not for parsing back)."""
    return json.dumps(v, separators=(",", ":")) if isinstance(v, list | dict) else str(v)


def yaml_text(v: Any) -> str:
    """A value as YAML text that reads back as the same value (an override's right side).

    str() would not round-trip: the string 'on' would come back as a boolean and the
    float 1e-05 as a string (PyYAML reads YAML 1.1, whose floats need a dot).
    """
    text = yaml.safe_dump(v, default_flow_style=True, width=10**9).strip()
    return text.removesuffix("...").strip()


def as_float_12(text: str, value: Any) -> Any:
    """`value` as YAML 1.2 reads `text`: '1e-5' is a float there, a string in PyYAML."""
    if isinstance(value, str) and _FLOAT_12.fullmatch(text.strip()):
        return float(text)
    return value


def check_key(key: str, where: str) -> str:
    """`key` if it may be a grid axis, else a one-line ScenarioError naming `where`."""
    if key in RESERVED:
        raise ScenarioError(f"{where}: not a grid key ({RESERVED[key]})")
    if not key or not all(key.split(".")):
        raise ScenarioError(f"{where}: expected a dotted scenario key such as controller.rho")
    return key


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
        values.append(as_float_12(v, value))
    if not key or not values:
        raise ScenarioError(f"--grid {text!r}: needs a key and at least one value")
    check_key(key, f"--grid {key}")
    return key, values


def command_line_axes(grids: list[str]) -> list[Axis]:
    """The axes of the --grid options, each key at most once."""
    parsed = [parse_grid(g) for g in grids]
    keys = [k for k, _ in parsed]
    twice = sorted({k for k in keys if keys.count(k) > 1})
    if twice:
        raise ScenarioError(
            f"--grid {twice[0]}: the key is given twice (give all values in one --grid)"
        )
    return [(k, tuple(v)) for k, v in parsed]


def merge_axes(file_axes: list[Axis], cli_axes: list[Axis]) -> list[Axis]:
    """The file's axes with the command line's: one of a file's key replaces it in place,
    the others follow."""
    given = dict(cli_axes)
    merged = [(k, given.pop(k, vals)) for k, vals in file_axes]
    return merged + [(k, vals) for k, vals in cli_axes if k in given]


def cells_of(axes: list[Axis]) -> list[Cell]:
    """The cartesian product of the axes, in axis order (no axis: no cell)."""
    if not axes:
        return []
    keys = [k for k, _ in axes]
    return [
        Cell(tuple(zip(keys, combo, strict=True)))
        for combo in itertools.product(*(vals for _, vals in axes))
    ]


def make_cells(grids: list[str]) -> list[Cell]:
    """The cells of --grid options alone."""
    return cells_of(command_line_axes(grids))


def cell_overrides(cell: Cell) -> tuple[str, ...]:
    """The cell as --set overrides."""
    return tuple(f"{k}={yaml_text(v)}" for k, v in cell.overrides)


def describe(axes: list[Axis]) -> str:
    """'reference.path=circle,eight x plant.mass_scale=1.0,1.3' (for `unimoto list`)."""
    return " x ".join(f"{k}={','.join(short(v) for v in vals)}" for k, vals in axes)
