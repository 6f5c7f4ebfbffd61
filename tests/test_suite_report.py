"""The suite's output fits on a screen: a summary, then only what moved or regressed;
absurd figures read as factors; warnings name the run that raised them."""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import pytest

from unimoto.harness.batch.attribution import named
from unimoto.harness.batch.report import MAX_ROWS, change, figure_lines, full_table
from unimoto.harness.cli import main


def test_a_change_is_a_percentage_within_ten_times_else_a_factor() -> None:
    assert change(1.2e-3, 1e-3) == "+20.0%"
    assert change(0.5, 1.0) == "-50.0%"
    assert change(31.556, 1.8651750805689497e43) == "5.91e+41x smaller"  # not "-100.0%"
    assert change(350.0, 1.0) == "350x larger"
    assert change(None, 1.0) == change(1.0, None) == "-"
    assert change(0.0, 0.0) == "0" and change(1.0, 0.0) == "was 0"


def _base(n: int) -> dict:
    return {"scenarios": {f"s{i:02d}": {"status": "ok", "rmse": {"x": 1.0}} for i in range(n)}}


def test_only_moved_figures_are_listed_and_at_most_max_rows() -> None:
    base = _base(40)
    base["scenarios"]["s00"]["compare"] = "status"  # status only: its figures are not held
    results = {name: {"status": "ok", "rmse": {"x": 1.0}} for name in base["scenarios"]}
    results["s00"]["rmse"]["x"] = 1e-43
    results["s01"]["rmse"]["x"] = 1.005  # less than 1 %: counted, not listed
    results["s04"]["rmse"]["x"] = 1.0 + 1e-10  # equal within the exact comparison
    results["s02"]["rmse"]["x"] = 1.05
    lines = figure_lines(results, base, {("s03", "rmse", "x")})
    assert lines[0] == (
        "39 figures held: 36 equal, 1 moved by less than 1% + atol, 2 moved more or regressed "
        "(below); 1 not held (no baseline figure, or a status-only entry)"
    )
    rows = [line.split()[:2] for line in lines[2:]]
    assert rows == [["s03", "x"], ["s02", "x"]]  # the regression first
    # Every figure moved: the list stops at MAX_ROWS.
    moved = {name: {"status": "ok", "rmse": {"x": 2.0}} for name in base["scenarios"]}
    lines = figure_lines(moved, base, set())
    assert len(lines) == 2 + MAX_ROWS + 1 and lines[-1].startswith("... and 19 more")
    # --verbose: every figure, the status-only entry's marked as not held
    table = full_table(results, base)
    assert len(table) == 41 and "not held" in table[1]


GOOD = """\
vehicle: unicycle
duration: 0.5
plant: {kind: model, timestep: 0.001}
controller: {kind: hinf, rate_hz: 100}
initial_error: {x: 0.1, y: -0.1, theta: 0.05}
"""


def test_suite_output_is_a_summary_and_the_regression(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name in ("a", "b", "c"):
        (tmp_path / f"{name}.yaml").write_text(GOOD)
    files = [str(tmp_path / f"{n}.yaml") for n in ("a", "b", "c")]
    argv = ["suite", *files, "--baseline", str(tmp_path / "b.json"), "--out", str(tmp_path / "o")]
    assert main([*argv, "--update"]) == 0
    capsys.readouterr()
    (tmp_path / "b.yaml").write_text(GOOD.replace("x: 0.1, y: -0.1", "x: 0.15, y: -0.15"))
    assert main(argv) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "3 scenarios: 3 ok"
    assert out[1].startswith("fingerprint: same software versions and CPU kind as the baseline")
    assert out[2] == "b: scenario changed since the baseline (hash); tolerances apply"
    assert out[3].startswith("21 figures held: 15 equal, 0 moved by less than 1% + atol, 6 moved")
    assert out[4].split() == ["scenario", "figure", "value", "baseline", "change"]
    assert {line.split()[0] for line in out[5:-1] if not line.startswith("REGRESSION")} == {"b"}
    assert [line for line in out if line.startswith("REGRESSION")]
    assert out[-1].startswith("3 scenarios, ") and "regression" in out[-1]
    assert len(out) < 20
    main([*argv, "--verbose"])
    assert len(capsys.readouterr().out.splitlines()) > len(out) + 20  # every figure


def test_warnings_name_the_run_that_raised_them(
    capsys: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    import mujoco

    from unimoto.harness.plants.health import route_warnings

    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body><joint name="j"/><geom size=".1"/></body></worldbody>'
        '<actuator><motor joint="j"/></actuator></mujoco>'
    )
    data = mujoco.MjData(model)
    data.ctrl[0] = float("nan")
    route_warnings()
    with caplog.at_level(logging.WARNING, logger="mujoco"), named("motorcycle_xy_only"):
        mujoco.mj_step(model, data)  # MuJoCo's own warning, as a diverging plant raises it
        warnings.warn("overflow in a plugin", RuntimeWarning, stacklevel=1)
    (message,) = [r.getMessage() for r in caplog.records]
    assert message.startswith("motorcycle_xy_only: MuJoCo: Nan, Inf or huge value in CTRL")
    assert capsys.readouterr().err.startswith(
        "motorcycle_xy_only: RuntimeWarning: overflow in a plugin ("
    )
    logging.getLogger("mujoco").warning("after the run")  # the prefix is gone
    assert caplog.records[-1].getMessage() == "after the run"
