"""The regression rule of the suite: baseline * (1 + rtol) + atol, statuses, missing entries."""

from __future__ import annotations

from pathlib import Path

from unimoto.harness.batch.suite import compare, updated_baseline

BASE = {
    "tolerance": {"rtol": 0.1, "atol": 1e-5},
    "scenarios": {
        "a": {"status": "ok", "rmse": {"x": 1e-3, "y": 2e-3}},
        "b": {
            "status": "ok",
            "rmse": {"x": 1e-3},
            "tolerance": {"rtol": 0.5, "per_state": {"x": {"atol": 0.0}}},
        },
    },
}


def run(x: float, y: float = 2e-3, status: str = "ok") -> dict:
    return {"status": status, "rmse": {"x": x, "y": y}}


def test_within_tolerance_passes_and_20_percent_worse_fails() -> None:
    assert compare({"a": run(1.0e-3 * 1.1 + 0.9e-5)}, BASE) == []
    worse = compare({"a": run(1.2e-3)}, BASE)
    assert [(f.scenario, f.kind, f.key) for f in worse] == [("a", "rmse", "x")]
    assert abs(worse[0].limit - (1e-3 * 1.1 + 1e-5)) < 1e-18
    assert "a: rmse.x = 1.2000e-03 exceeds" in worse[0].line()


def test_per_scenario_and_per_state_tolerances() -> None:
    assert compare({"b": run(1.49e-3)}, BASE) == []
    assert len(compare({"b": run(1.51e-3)}, BASE)) == 1


def test_status_change_missing_entry_and_nan_are_regressions() -> None:
    kinds = {f.kind for f in compare({"a": run(1e-3, status="fell")}, BASE)}
    assert kinds == {"status"}
    assert compare({"new": run(1e-3)}, BASE)[0].kind == "missing"
    assert compare({"a": run(float("nan"))}, BASE)[0].key == "x"
    assert compare({"a": {"status": "ok", "rmse": {"y": 1e-3}}}, BASE)[0].key == "x"


def test_update_keeps_tolerances_and_other_entries() -> None:
    new = updated_baseline({"b": run(5e-4)}, BASE)
    assert new["scenarios"]["b"]["rmse"] == {"x": 5e-4, "y": 2e-3}
    assert new["scenarios"]["b"]["tolerance"] == BASE["scenarios"]["b"]["tolerance"]
    assert new["scenarios"]["a"] == BASE["scenarios"]["a"]
    assert compare({"b": run(5e-4)}, new) == []


def test_status_only_entries_ignore_figures() -> None:
    base = {"scenarios": {"f": {"status": "fell", "rmse": {"x": 1e-3}, "compare": "status"}}}
    assert compare({"f": {"status": "fell", "rmse": {"x": 5.0}}}, base) == []
    assert [f.kind for f in compare({"f": {"status": "ok", "rmse": {"x": 1e-3}}}, base)] == [
        "status"
    ]
    assert (
        updated_baseline({"f": {"status": "fell", "rmse": {"x": 2.0}}}, base)["scenarios"]["f"][
            "compare"
        ]
        == "status"
    )


def test_ceiling_fails_a_figure_the_baseline_would_pass_and_survives_update() -> None:
    base = {"scenarios": {"c": {"status": "ok", "rmse": {"x": 4.5e-3}, "ceiling": {"x": 4.8e-3}}}}
    assert compare({"c": {"status": "ok", "rmse": {"x": 4.79e-3}}}, base) == []
    # 4.9e-3 is within the 10 % tolerance of the baseline, but above the ceiling.
    over = compare({"c": {"status": "ok", "rmse": {"x": 4.9e-3}}}, base)
    assert [(f.kind, f.key, f.limit) for f in over] == [("ceiling", "x", 4.8e-3)]
    assert "c: rmse.x = 4.9000e-03 exceeds its ceiling 4.8000e-03" == over[0].line()
    assert [f.kind for f in compare({"c": {"status": "ok", "rmse": {}}}, base)] == [
        "rmse",
        "ceiling",
    ]
    new = updated_baseline({"c": {"status": "ok", "rmse": {"x": 1e-3}}}, base)
    assert new["scenarios"]["c"]["ceiling"] == {"x": 4.8e-3}


# --- the baseline cannot record a failure as a pass ---------------------------------

GOOD = """\
vehicle: unicycle
duration: 0.5
plant: {kind: model, timestep: 0.001}
controller: {kind: hinf, rate_hz: 100}
"""


def test_an_error_entry_or_an_error_run_is_a_regression() -> None:
    base = {"scenarios": {"e": {"status": "error"}, "a": {"status": "ok", "rmse": {"x": 1e-3}}}}
    found = compare({"e": {"status": "error"}, "a": {"status": "error"}}, base)
    assert [(f.scenario, f.kind) for f in found] == [("a", "error"), ("e", "error")]
    assert "the run has status error" in found[0].line()
    # A baseline entry that recorded an error is one even when the run now works.
    assert [f.kind for f in compare({"e": run(1e-3)}, base)] == ["error"]
    assert "the baseline entry has status error" in compare({"e": run(1e-3)}, base)[0].line()


def _suite(argv: list[str], capsys: object) -> tuple[int, str]:
    from unimoto.harness.cli import main

    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    err = capsys.readouterr().err  # type: ignore[attr-defined]
    return rc, err


def test_update_with_a_broken_scenario_leaves_the_baseline_byte_identical(
    tmp_path: Path, capsys: object
) -> None:
    folder = tmp_path / "scenarios"
    folder.mkdir()
    (folder / "a.yaml").write_text(GOOD)
    (folder / "b.yaml").write_text(GOOD.replace("duration: 0.5", "duration: 0.3"))
    baseline = tmp_path / "baseline.json"
    out = str(tmp_path / "out")
    rc, err = _suite(
        ["suite", str(folder), "--baseline", str(baseline), "--update", "--out", out], capsys
    )
    assert rc == 0, err
    before = baseline.read_bytes()
    for broken, needle in (
        ("vehicle: unicycle\nduration: [\n", "not valid YAML"),  # does not load
        (
            GOOD.replace(
                "duration: 0.5",
                "duration: 0.5\nname: c\nreference: {path: waypoints, waypoints: [[0, 0], [0, 0]]}",
            ),
            "repeats waypoints",
        ),  # does not build
    ):
        (folder / "c.yaml").write_text(broken)
        rc, err = _suite(
            ["suite", str(folder), "--baseline", str(baseline), "--update", "--out", out], capsys
        )
        assert rc == 2, err
        assert len(err.strip().splitlines()) == 1 and "not updated" in err and needle in err, err
        assert baseline.read_bytes() == before
        # Without --update the broken scenario is a regression: exit 1.
        rc, err = _suite(["suite", str(folder), "--baseline", str(baseline), "--out", out], capsys)
        assert rc == 1, err


def test_two_scenarios_with_one_run_name_are_an_error(tmp_path: Path, capsys: object) -> None:
    for sub in ("one", "two"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "same.yaml").write_text(GOOD)
    (tmp_path / "one" / "other.yaml").write_text(GOOD + "name: same2\n")
    (tmp_path / "two" / "renamed.yaml").write_text(GOOD + "name: same2\n")
    for pair in (("one/same.yaml", "two/same.yaml"), ("one/other.yaml", "two/renamed.yaml")):
        argv = ["suite", *(str(tmp_path / p) for p in pair), "--out", str(tmp_path / "out")]
        rc, err = _suite([*argv, "--baseline", str(tmp_path / "b.json"), "--update"], capsys)
        assert rc == 2 and "is also that of" in err, err
        assert not (tmp_path / "b.json").exists() and not (tmp_path / "out").exists()
