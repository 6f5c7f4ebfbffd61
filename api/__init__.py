"""unimoto: an evaluation harness for nonlinear control and estimation of wheeled vehicles.

The Python API is `run` and `load_scenario`; the command line (`unimoto`, or
`python -m unimoto`) is a thin layer over them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path

    from unimoto.harness.run import Outcome
    from unimoto.harness.scenario import Scenario

__all__ = ["load_scenario", "run"]


def load_scenario(source: str | Path, overrides: list[str] | None = None) -> Scenario:
    """The typed scenario of a file or a shipped scenario's name, with `--set` style overrides."""
    from unimoto.harness.scenario import load_named

    return load_named(source, overrides)


def run(scenario: Scenario, *, out_dir: str | Path) -> Outcome:
    """Build, simulate and write the outputs of one scenario (see `unimoto.harness.run.run`)."""
    from pathlib import Path

    from unimoto.harness.run import run as _run

    return _run(scenario=scenario, out_dir=Path(out_dir))
