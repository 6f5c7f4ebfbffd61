"""unimoto: an evaluation harness for nonlinear control and estimation of wheeled vehicles.

The Python API is `run` and `load_scenario`; the command line (`unimoto`, or
`python -m unimoto`) is a thin layer over them::

    import unimoto

    out = unimoto.run("unicycle_circle")                 # a shipped name, nothing written
    out.status, out.rmse["x"], out.t, out.x, out.x_ref   # metrics and arrays in memory
    out = unimoto.run("my.yaml", out_dir="runs", overrides=["controller.rho=20"])
    out.json_path, out.rrd_path, out.npz_path            # the three files

    class MyLaw:                                         # any object with reset and __call__
        def reset(self, u0): ...
        def __call__(self, t, belief, ref): return ref.input(t)

    unimoto.run("unicycle_circle", controller=MyLaw())

The plugin contract (what a controller or estimator object must have, and what a
scenario's `kind: plugin` factory receives) is `unimoto.harness.plugins`. Nothing heavy
is imported with the package: `run`, `load_scenario` and the names `Outcome`,
`Scenario`, `ScenarioError` load what they need when first used.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from unimoto.harness.run import Outcome
    from unimoto.harness.scenario import Scenario
    from unimoto.models.errors import ScenarioError

__all__ = ["Outcome", "Scenario", "ScenarioError", "load_scenario", "run"]


def load_scenario(source: str | os.PathLike[str], overrides: Sequence[str] = ()) -> Scenario:
    """The typed scenario of a file or a shipped scenario's name, with `--set` style overrides.

    source: a scenario YAML file, or the name of a shipped scenario (`unimoto list`); a file
    that exists wins over a shipped name. overrides: "dotted.key=value" strings, the value
    parsed as YAML, validated like the file. Raises ScenarioError (one line naming the
    file, or the override, and the field) on bad input, a wrong argument type included.
    """
    from unimoto.harness.scenario import load_named

    return load_named(_source(source), _overrides(overrides))


def run(
    scenario: Scenario | str | os.PathLike[str],
    *,
    out_dir: str | os.PathLike[str] | None = None,
    overrides: Sequence[str] = (),
    controller: object | None = None,
    estimator: object | None = None,
    progress: bool = False,
    backend: str = "auto",
) -> Outcome:
    """Build and simulate one scenario; return its Outcome (metrics, arrays, file paths).

    scenario: a Scenario (from `load_scenario`; it is validated again, so one built with
      `model_construct` or changed in place is checked like a file), a scenario file's
      path, or a shipped scenario's name.
    out_dir: where to write NAME.json, NAME.npz and NAME.rrd (str or path); None (the
      default) writes nothing and the Outcome's paths are None.
    overrides: "dotted.key=value" strings as `--set` takes them (a list or tuple of
      strings, or one string), applied to the scenario (a Scenario object too) and
      validated like a file.
    controller / estimator: an object to run in place of the scenario's own, for
      interactive work without a factory string; it must satisfy the protocol of
      unimoto.harness.plugins (docs/plugins.md; a controller: reset(u0) and
      __call__(t, belief, ref) -> u), checked before the run. The metrics record it as
      {"object": "module.Type"} under "plugins". Such a run is named NAME+Type (its
      files too: `NAME+MyLaw.json`), so it never overwrites the files of the scenario's
      own run in the same out_dir.
    progress: show a progress bar on stderr.
    backend: "compiled", "interpreted" (the same kernels run as written: the same figures,
      no compile) or "auto" (compiled when the disk cache holds this run's compiled step,
      else interpreted while a background process compiles it).

    A run that fails (the vehicle falls, a plugin raises or calls sys.exit, ...) returns
    normally: its `status` says what happened, and a plugin's traceback is in
    metrics["traceback"]. Bad input raises ScenarioError naming the argument or the
    field, before anything runs.
    """
    from pathlib import Path

    from unimoto.harness.run import run as _run
    from unimoto.harness.scenario import Scenario, validate_overridden

    if backend not in ("auto", "compiled", "interpreted"):
        from unimoto.models.errors import ScenarioError

        raise ScenarioError(f"backend: must be auto, compiled or interpreted, got {backend!r}")
    extra = _overrides(overrides)
    if isinstance(scenario, Scenario):
        source = scenario.name or "scenario"
        scn = validate_overridden(_scenario_tree(scenario), extra, source=source)
    else:
        source = _source(scenario, "scenario")
        scn = load_scenario(source, extra)
    if out_dir is not None and not isinstance(out_dir, str | os.PathLike):
        raise _error(
            f"out_dir: expected a folder path (str or os.PathLike) or None, got {out_dir!r}"[:300]
        )
    if not isinstance(progress, bool):
        raise _error(f"progress: expected True or False, got {progress!r}")
    return _run(
        scenario=scn,
        out_dir=None if out_dir is None else Path(out_dir),
        source=source,
        progress=progress,
        controller=controller,
        estimator=estimator,
        backend=backend,  # type: ignore[arg-type]
    )


def _error(text: str) -> Exception:
    from unimoto.harness.scenario import one_line
    from unimoto.models.errors import ScenarioError

    return ScenarioError(one_line(text))


def _source(source: object, argument: str = "source") -> str:
    """A scenario's path or shipped name as text; ScenarioError naming `argument` else."""
    if isinstance(source, str | os.PathLike):
        text = os.fspath(source)
        if isinstance(text, str):
            return text
    raise _error(
        f"{argument}: expected a Scenario, a scenario file's path or a shipped scenario's "
        f"name, got {type(source).__name__} {source!r}"[:300]
    )


def _scenario_tree(scn: Scenario) -> dict[str, Any]:
    """The Scenario's fields as a plain tree, to be validated again (a Scenario made with
    model_construct, or changed behind pydantic's back, may hold anything)."""
    import warnings

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pydantic's serializer warns of unexpected types
            tree: dict[str, Any] = scn.model_dump(mode="python", warnings=False)
    except Exception as exc:
        what = " ".join(str(exc).split())[:200]
        raise _error(f"scenario: the Scenario object cannot be read ({what})") from None
    return tree


def _overrides(overrides: object) -> list[str]:
    """The overrides as a list of strings; ScenarioError naming the argument else.

    One string is one override, not a sequence of one-character ones."""
    if isinstance(overrides, str):
        return [overrides]
    if not isinstance(overrides, list | tuple):
        raise _error(
            "overrides: expected a list of 'key=value' strings (or one string), got "
            f"{type(overrides).__name__} {overrides!r}"[:300]
        )
    for i, o in enumerate(overrides):
        if not isinstance(o, str):
            raise _error(f"overrides[{i}]: expected a 'key=value' string, got {o!r}"[:300])
    return list(overrides)


def __getattr__(name: str) -> Any:
    """The result, scenario and error types, imported on first use (keeps `import unimoto`
    light: the command line sets its thread environment before numpy loads)."""
    if name == "Outcome":
        from unimoto.harness.run import Outcome

        return Outcome
    if name == "Scenario":
        from unimoto.harness.scenario import Scenario

        return Scenario
    if name == "ScenarioError":
        from unimoto.models.errors import ScenarioError

        return ScenarioError
    raise AttributeError(f"module 'unimoto' has no attribute {name!r}")
