"""The controller and estimator sections are one model per kind: a key of another kind is
refused, naming the kind that has it; a --set mistake is blamed on the override; every
shipped scenario still loads, with the values its file gives."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from unimoto.harness import shipped
from unimoto.harness.batch.sweep_file import read_sweep_file
from unimoto.harness.cli import main
from unimoto.harness.scenario import (
    KINDS,
    apply_overrides,
    kind_keys,
    load,
    load_named,
    validate,
)
from unimoto.models.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(
    [
        *ROOT.glob("scenarios/*.yaml"),
        *ROOT.glob("scenarios/sweeps/*.yaml"),
        *ROOT.glob("examples/*.yaml"),
    ]
)


def _error(path: Path, overrides: list[str] | None = None) -> str:
    with pytest.raises(ScenarioError) as err:
        load(path, overrides)
    msg = str(err.value)
    assert len(msg.splitlines()) == 1, msg
    return msg


@pytest.mark.parametrize(
    ("section", "needle"),
    [
        (
            "controller: {kind: hinf, poles: [-1.0, -2.0]}",
            "controller.poles: unknown key for controller.kind hinf "
            "(a key of controller.kind flatness)",
        ),
        (
            "estimator: {kind: ekf, theta: 0.3}",
            "estimator.theta: unknown key for estimator.kind ekf (a key of estimator.kind hinf)",
        ),
        (
            "estimator: {kind: none, measure: [x, y]}",
            "estimator.measure: unknown key for estimator.kind none (a key of estimator.kind",
        ),
        (
            "controller: {kind: none, rho: 20}",
            "controller.rho: unknown key for controller.kind none (a key of controller.kind hinf)",
        ),
        (
            "controller: {kind: lqr, rho_margin: 2}",
            "controller.rho_margin: unknown key for controller.kind lqr",
        ),
        (
            "controller: {kind: flatness, wibble: 1}",
            "controller.wibble: unknown key for controller",
        ),
        (
            "controller: {kind: pid}",
            "controller.kind: Input should be 'hinf', 'lqr', 'flatness', 'none' or 'plugin' "
            "(got 'pid')",
        ),
        ("controller: {poles: [-1, -2]}", "controller.poles: unknown key for controller.kind hinf"),
    ],
)
def test_a_key_of_another_kind_is_refused_naming_file_and_field(
    tmp_path: Path, section: str, needle: str
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(f"vehicle: unicycle\nduration: 1\n{section}\n")
    msg = _error(path)
    assert msg == f"{path}: {needle}" or msg.startswith(f"{path}: {needle}"), msg


def test_each_kind_has_its_own_keys() -> None:
    common = {"kind", "rate_hz", "model_terms"}
    assert kind_keys("controller", "none") == common
    assert kind_keys("controller", "hinf") - kind_keys("controller", "lqr") == {"rho", "rho_margin"}
    assert kind_keys("controller", "flatness") == common | {"poles", "xi_min"}
    assert kind_keys("controller", "plugin") == common | {"factory", "params"}
    assert kind_keys("estimator", "none") == {"kind"}
    assert kind_keys("estimator", "hinf") - kind_keys("estimator", "ekf") == {"theta"}
    assert {"factory", "params"} <= kind_keys("estimator", "plugin")
    assert "process_var" not in kind_keys("estimator", "plugin")


def _equal(given: Any, loaded: Any) -> bool:
    """A value as the YAML file gives it equals the loaded one (tuples read as lists)."""
    if isinstance(given, dict):
        return isinstance(loaded, dict) and all(
            k in loaded and _equal(v, loaded[k]) for k, v in given.items()
        )
    if isinstance(given, list):
        if not isinstance(loaded, list | tuple) or len(given) != len(loaded):
            return False
        return all(_equal(a, b) for a, b in zip(given, loaded, strict=True))
    return bool(given == loaded)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_shipped_scenario_loads_with_the_values_its_file_gives(path: Path) -> None:
    sweep = read_sweep_file(path)  # a sweep file's scenario, without its grid and seeds
    raw = sweep.raw
    scn = validate(raw, source=str(path))
    dumped = scn.model_dump(mode="python")
    assert _equal(yaml.safe_load(yaml.safe_dump(raw)), dumped), path
    # Only the keys of its kinds: a shipped file never held a key that did nothing.
    for section in ("controller", "estimator"):
        kind = dumped[section]["kind"]
        assert set(dumped[section]) == kind_keys(section, kind)
        assert kind in KINDS[section]


def test_a_kind_switched_by_set_drops_the_file_s_keys_of_the_old_kind() -> None:
    # The payload sweep grids estimator.kind over hinf and none; unicycle_circle's
    # H-infinity keys give way to flatness (examples/side_by_side.sh does this).
    sweep = shipped.sweep_path("motorcycle_payload")
    assert sweep is not None
    raw = apply_overrides(read_sweep_file(sweep).raw, ["estimator.kind=none"])
    assert validate(raw, source=str(sweep)).estimator.kind == "none"
    flat = load_named("unicycle_circle", ["controller.kind=flatness"])
    assert flat.controller.kind == "flatness" and flat.controller.rate_hz == 100.0
    lqr = load_named("unicycle_circle", ["controller.kind=lqr"])
    assert lqr.controller.q == [10.0, 10.0, 10.0]  # a key both kinds have is kept
    # A key set by --set is kept and checked, not dropped.
    with pytest.raises(ScenarioError, match=r"^--set controller.rho=3: controller.rho: unknown"):
        load_named("unicycle_circle", ["controller.rho=3", "controller.kind=flatness"])


# --- a --set mistake names the override ---------------------------------------------


@pytest.mark.parametrize(
    ("overrides", "start"),
    [
        (["controler.rho=20"], "--set controler.rho=20: controler: unknown key (on "),
        (["controller.rho=-1"], "--set controller.rho=-1: controller.rho: Input should be"),
        (
            ["controller={kind: lqr, rho: 1}"],
            "--set controller={kind: lqr, rho: 1}: controller.rho",
        ),
        (["duration=1", "vehicle=motorcycle"], "--set duration=1 --set vehicle=motorcycle: "),
    ],
)
def test_a_set_mistake_names_the_override_not_the_shipped_file(
    overrides: list[str], start: str
) -> None:
    with pytest.raises(ScenarioError) as err:
        load_named("unicycle_circle", overrides)
    msg = str(err.value)
    path = shipped.scenario_path("unicycle_circle")
    assert msg.startswith(start), msg
    assert msg.endswith(f"(on {path})") and not msg.startswith(str(path))


def test_a_file_mistake_is_still_the_file_s_with_a_good_set(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text("duration: 1\ncontroller: {kind: hinf, rhoo: 1}\n")
    assert _error(path, ["seed=3"]).startswith(f"{path}: controller.rhoo: unknown key")


# --- a key with a line break is one line --------------------------------------------

BREAKS = ["a\nb", "a\rb", "a\r\nb", "a\x0bb", "a\x1cb", "a\x85b", "a\u2028b", "a\u2029b"]


@pytest.mark.parametrize("key", BREAKS, ids=[repr(k) for k in BREAKS])
def test_a_key_holding_a_line_break_gives_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], key: str
) -> None:
    import json

    good = tmp_path / "good.yaml"
    good.write_text("duration: 0.01\nplant: {kind: model}\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"duration: 0.01\nplant: {{kind: model}}\n{json.dumps(key)}: 1\n")
    nested = tmp_path / "nested.yaml"
    nested.write_text(f"duration: 0.01\ninitial_error: {{{json.dumps(key)}: 0.1}}\n")
    runs = [
        ["run", str(bad)],
        ["run", str(nested)],
        ["run", str(good), "--set", f"{key}=1"],
        ["run", str(good), "--set", f"plant.{key}=1"],
        ["run", str(good), "--set", f"controller.kind={json.dumps(key)}"],
    ]
    for argv in runs:
        rc = main([*argv, "--out", str(tmp_path / "out")])
        err = capsys.readouterr().err
        assert rc == 2, err
        assert len(err.strip().splitlines()) == 1, err
        assert repr(key)[1:-1] in err  # escaped as Python writes it
    assert not (tmp_path / "out").exists()
