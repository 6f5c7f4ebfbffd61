"""The scenario schema: defaults, overrides, and one-line errors that name file and field."""

from __future__ import annotations

from pathlib import Path

import pytest

from unimoto.harness.scenario import apply_overrides, load, parse_override, to_yaml
from unimoto.models.errors import ScenarioError

GOOD = """\
vehicle: unicycle
duration: 10
reference: {path: circle, speed: 1.0}
controller: {kind: hinf, rho: 10}
"""


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def error_of(path: Path, overrides: list[str] | None = None) -> str:
    with pytest.raises(ScenarioError) as exc:
        load(path, overrides)
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_defaults_and_name_from_stem(tmp_path: Path) -> None:
    scn = load(write(tmp_path, GOOD, "my_run.yaml"))
    assert scn.name == "my_run"
    assert scn.duration == 10.0
    assert scn.plant.kind == "mujoco" and scn.plant.timestep == 0.001
    assert scn.controller.on_infeasible == "raise_rho"
    assert scn.state_names == ("x", "y", "theta")


@pytest.mark.parametrize(
    ("text", "field"),
    [
        (GOOD + "colour: red\n", "colour: unknown key"),
        (GOOD.replace("duration: 10", "duration: -1"), "duration: Input should be greater than 0"),
        (GOOD.replace("duration: 10", "duration: ten"), "duration: Input should be a valid number"),
        (GOOD.replace("kind: hinf", "kind: pid"), "controller.kind: Input should be"),
        (GOOD.replace("rho: 10", "rho: 0"), "controller.rho: Input should be greater than or"),
        (GOOD.replace("rho: 10", "rhoo: 10"), "controller.rhoo: unknown key"),
        (GOOD.replace("path: circle", "path: slalom"), "reference.path 'slalom' is not a unicycle"),
        (GOOD + "initial_error: {psi: 0.1}\n", "initial_error.psi is not a unicycle state"),
        (GOOD + "estimator: {kind: ekf, measure: [x, y], noise_std: [0.1]}\n", "noise_std has 1"),
        (GOOD + "estimator: {kind: ekf, measure: [psi], noise_std: [0.1]}\n", "estimator.measure"),
        (GOOD.replace("rho: 10", "rho: 10, model_terms: [gyroscopic]"), "model_terms extends"),
        (GOOD.replace("rho: 10", "rho: 10, model_terms: [drag]"), "controller.model_terms.0"),
        (GOOD + "plant: {payload_kg: 20}\n", "plant.payload_kg belongs to the MuJoCo motorcycle"),
        (GOOD + "plant: {trail: 0.05}\n", "plant.trail belongs to the MuJoCo motorcycle"),
        (GOOD + "plant: {kind: model, mass_scale: 1.3}\n", "the model plant has no mass"),
        (GOOD + "plant: {payload_kg: -1}\n", "plant.payload_kg: Input should be greater"),
        (GOOD + "plant: {payload_pos: [0, 0]}\n", "plant.payload_pos"),
    ],
)
def test_bad_scenarios_name_file_and_field(tmp_path: Path, text: str, field: str) -> None:
    path = write(tmp_path, text)
    msg = error_of(path)
    assert msg.startswith(str(path) + ": ")
    assert field in msg


def test_missing_file_and_bad_yaml(tmp_path: Path) -> None:
    assert "file not found" in error_of(tmp_path / "nope.yaml")
    assert "not valid YAML at line" in error_of(write(tmp_path, "a: 1\nb: [1, 2\n"))
    assert "must be a YAML mapping" in error_of(write(tmp_path, "- 1\n- 2\n"))


def test_overrides_are_yaml_and_validated(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD)
    scn = load(
        path,
        [
            "controller.rho=20",
            "reference.waypoints=[[0,0],[5,1],[9,4]]",
            "reference.path=waypoints",
        ],
    )
    assert scn.controller.rho == 20.0
    assert scn.reference.waypoints == [(0.0, 0.0), (5.0, 1.0), (9.0, 4.0)]
    assert "controller.rho: Input should be greater than or equal to 0.001" in error_of(
        path, ["controller.rho=-2"]
    )
    assert "plant.colour: unknown key" in error_of(path, ["plant.colour=1"])
    with pytest.raises(ScenarioError, match="expected KEY=VALUE"):
        parse_override("controller.rho")


def test_override_does_not_touch_the_original_tree() -> None:
    raw = {"controller": {"rho": 1.0}}
    new = apply_overrides(raw, ["controller.rho=3", "seed=4"])
    assert raw == {"controller": {"rho": 1.0}}
    assert new == {"controller": {"rho": 3}, "seed": 4}


def test_resolved_yaml_round_trips(tmp_path: Path) -> None:
    scn = load(write(tmp_path, GOOD))
    again = load(write(tmp_path, to_yaml(scn), "again.yaml"))
    assert again == scn
