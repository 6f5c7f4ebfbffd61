"""The package data: the MJCF models and the shipped scenarios, read with importlib.resources.

Nothing here depends on the working directory or on where a source file lies, so an
editable install, a wheel and a zipped install all find the same files. MuJoCo and
the YAML loader need real paths: `importlib.resources.as_file` gives one (for an
ordinary install it is the installed file itself).
"""

from __future__ import annotations

from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

BASELINE = "baseline.json"


def _scenarios_root() -> Traversable:
    return resources.files("unimoto.scenarios")


def mjcf_path(filename: str) -> Path:
    """The path of a shipped MJCF file (unicycle.xml, motorcycle.xml, benchmark_bicycle.xml)."""
    with resources.as_file(resources.files("unimoto.assets") / "mjcf" / filename) as p:
        return Path(p)


def scenario_names() -> list[str]:
    """The names of the shipped scenarios (their file stems), sorted."""
    return sorted(
        e.name.removesuffix(".yaml")
        for e in _scenarios_root().iterdir()
        if e.name.endswith(".yaml")
    )


def scenario_path(name: str) -> Path | None:
    """The path of the shipped scenario `name`, or None when there is no such scenario."""
    entry = _scenarios_root() / f"{name}.yaml"
    if "/" in name or "\\" in name or not entry.is_file():
        return None
    with resources.as_file(entry) as p:
        return Path(p)


def scenarios_dir() -> Path:
    """The folder of the shipped scenarios (the suite's default)."""
    with resources.as_file(_scenarios_root()) as p:
        return Path(p)


def baseline_path() -> Path:
    """The shipped baseline of the suite."""
    return scenarios_dir() / BASELINE


def sweep_names() -> list[str]:
    """The names of the shipped sweeps (scenarios/sweeps/*.yaml stems), sorted."""
    return sorted(
        e.name.removesuffix(".yaml")
        for e in (_scenarios_root() / "sweeps").iterdir()
        if e.name.endswith(".yaml")
    )


def sweep_path(name: str) -> Path | None:
    """The path of the shipped sweep scenario `name` (scenarios/sweeps/NAME.yaml), or None."""
    entry = _scenarios_root() / "sweeps" / f"{name}.yaml"
    if "/" in name or not entry.is_file():
        return None
    with resources.as_file(entry) as p:
        return Path(p)
