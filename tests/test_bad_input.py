"""Bad input as a new user gives it: exit 2, one line on stderr naming the file and the
field, no traceback, no output files (the README's command-line section).

The command line runs in this process (`unimoto.harness.cli.main`), which is what the
console script calls; test_cli.py checks the same contract through a subprocess.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from unimoto.harness.cli import main

GOOD = """\
vehicle: unicycle
duration: 1.0
plant: {kind: model, timestep: 0.001}
reference: {path: circle, speed: 1.0}
controller: {kind: hinf, rate_hz: 100}
"""


def call(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of `unimoto ARGV`; argparse's exits are caught too."""
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    captured = capsys.readouterr()
    return rc, captured.out, captured.err


def files_under(root: Path) -> set[Path]:
    return {p for p in root.rglob("*") if p.is_file()}


def refused(argv: list[str], capsys: pytest.CaptureFixture[str], root: Path) -> str:
    """Run `unimoto ARGV`, assert the bad-input contract, return the one line."""
    before = files_under(root)
    rc, _, err = call(argv, capsys)
    assert rc == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert files_under(root) == before  # no output anywhere, inside --out or beside it
    return lines[0]


def write(tmp_path: Path, text: str | bytes, name: str = "bad.yaml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


# --- strict YAML ------------------------------------------------------------------

_BOMB = "".join(
    f"{n}: &{n} [{', '.join([f'*{p}'] * 10 if p else ['1'] * 10)}]\n"
    for n, p in zip("abcdef", ["", *"abcde"], strict=True)
)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "holds no scenario"),
        ("null\n", "holds no scenario"),
        ("# a scenario\n# still to write\n", "holds no scenario"),
        (GOOD + "duration: 2.0\n", "duration: duplicate key (line 6)"),
        (
            GOOD.replace("rate_hz: 100}", "rate_hz: 100, rate_hz: 50}"),
            "controller.rate_hz: duplicate key",
        ),
        (GOOD + "estimator:\n  kind: ekf\n  theta: 0\n  kind: ukf\n", "estimator.kind: duplicate"),
        ("vehicle: unicycle\nname: caf\xe9\n".encode("latin-1"), "not UTF-8 text (byte 0xe9"),
        (GOOD + "reference: " + "[" * 200 + "]" * 200 + "\n", "nested more than 16 levels"),
        (GOOD.replace("duration: 1.0", "duration: .nan"), "duration: must be finite"),
        (GOOD + "initial_error: {x: .inf}\n", "initial_error.x: must be finite"),
        (GOOD.replace("rate_hz: 100}", "rate_hz: 100, q: [1, -.inf, 1]}"), "q.1: must be finite"),
        (GOOD.replace("speed: 1.0", "speed: 1e999"), "reference.speed: must be finite"),
        (_BOMB, "more than 100000 values"),
        (GOOD + "---\nduration: 2\n", "not valid YAML"),
        ("- vehicle: unicycle\n", "must be a YAML mapping"),
    ],
)
def test_malformed_yaml_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str | bytes, needle: str
) -> None:
    scn = write(tmp_path, text)
    line = refused(["run", str(scn), "--out", str(tmp_path / "out")], capsys, tmp_path)
    assert str(scn) in line and needle in line, line


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("controller={rho: 1, rho: 2}", "rho: duplicate key"),
        ("duration=.nan", "duration: must be finite"),
        ("initial_error={theta: -.inf}", "initial_error.theta: must be finite"),
        ("plant=" + "[" * 40 + "]" * 40, "nested more than 16"),
    ],
)
def test_malformed_overrides_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], override: str, needle: str
) -> None:
    scn = write(tmp_path, GOOD, "good.yaml")
    argv = ["run", str(scn), "--out", str(tmp_path / "out"), "--set", override]
    assert needle in refused(argv, capsys, tmp_path)


# --- names are file stems -----------------------------------------------------------

BAD_NAMES = ["../escaped", "ABSOLUTE", "sub/dir", ".", "..", "a\nb", "x" * 201, "a\\b"]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_unsafe_names_are_refused_from_the_file_and_from_set(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    import json

    if name == "ABSOLUTE":  # a path inside tmp_path, so that an escape would be seen
        name = str(tmp_path / "absolute")
    scn = write(tmp_path, GOOD + f"name: {json.dumps(name)}\n")
    out = tmp_path / "out"
    line = refused(["run", str(scn), "--out", str(out)], capsys, tmp_path)
    assert f"{scn}: name: " in line, line
    good = write(tmp_path, GOOD, "good.yaml")
    override = f"name={json.dumps(name)}"
    line = refused(["run", str(good), "--out", str(out), "--set", override], capsys, tmp_path)
    # The override is the culprit, not the file it was applied to (which is named after it).
    assert line.startswith(f"unimoto: error: --set {override}: name: ".replace("\n", "\\n")), line
    assert line.endswith(f"(on {good})"), line
    line = refused(
        ["sweep", str(good), "--grid", "controller.rho=5,10", "--out", str(out), "--set", override],
        capsys,
        tmp_path,
    )
    assert "name: " in line, line


def test_file_stem_that_is_not_a_safe_name_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scn = write(tmp_path, GOOD, ".hidden.yaml")
    line = refused(["run", str(scn), "--out", str(tmp_path / "out")], capsys, tmp_path)
    assert "name (the file's stem)" in line


def test_a_name_with_dots_lands_inside_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scn = write(tmp_path, GOOD + "name: run.v2\n")
    out = tmp_path / "deep" / "out"
    rc, _, err = call(["run", str(scn), "--out", str(out)], capsys)
    assert rc == 0, err
    assert files_under(tmp_path) == {scn} | {out / f"run.v2.{s}" for s in ("json", "npz", "rrd")}


# --- time is exact or refused -------------------------------------------------------


@pytest.mark.parametrize(
    ("override", "needles"),
    [
        (["controller.rate_hz=300"], ("controller.rate_hz 300", "plant.timestep 0.001")),
        (["controller.rate_hz=150"], ("controller.rate_hz 150", "plant.timestep 0.001")),
        (["plant.timestep=0.003"], ("controller.rate_hz 100", "plant.timestep 0.003")),
        (["controller.rate_hz=0.1", "duration=2"], ("controller.rate_hz 0.1", "10000 physics")),
        (["controller.rate_hz=1", "duration=2.5"], ("duration 2.5 s", "controller.rate_hz 1")),
        (["duration=1.234"], ("duration 1.234", "control periods")),
        (["plant.timestep=1e-9"], ("plant.timestep 1e-09", "10000000 physics steps")),
        (["controller.rate_hz=0.5", "duration=4"], ("2000 physics steps", "more than 1000")),
        (["controller.rate_hz=2000"], ("faster than the physics step",)),
    ],
)
def test_inexact_time_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], override: list[str], needles: tuple
) -> None:
    scn = write(tmp_path, GOOD, "good.yaml")
    argv = ["run", str(scn), "--out", str(tmp_path / "out")]
    for o in override:
        argv += ["--set", o]
    line = refused(argv, capsys, tmp_path)
    assert str(scn) in line
    for needle in needles:
        assert needle in line, line


# --- the output folder, checked before the run --------------------------------------


def _out_cases(tmp_path: Path) -> list[Path]:
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder\n")
    return [a_file, a_file / "sub", Path("/proc/unimoto-cannot-create/out")]


def test_bad_output_folder_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 600 simulated seconds would take a minute: a refusal in well under that came first.
    long = write(tmp_path, GOOD.replace("duration: 1.0", "duration: 600.0"), "long.yaml")
    for out in _out_cases(tmp_path):
        for argv in (
            ["run", str(long), "--out", str(out)],
            ["suite", str(long), "--out", str(out), "--baseline", str(tmp_path / "b.json")],
            ["sweep", str(long), "--grid", "controller.rho=5,10", "--out", str(out)],
        ):
            t0 = time.perf_counter()
            line = refused(argv, capsys, tmp_path)
            assert time.perf_counter() - t0 < 10.0
            assert line.startswith(f"unimoto: error: --out {out}: "), line


def test_jobs_below_one_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scn = write(tmp_path, GOOD, "good.yaml")
    out = str(tmp_path / "out")
    for jobs in ("0", "-3", "two"):
        line = refused(["suite", str(scn), "--jobs", jobs, "--out", out], capsys, tmp_path)
        assert "--jobs" in line
        argv = ["sweep", str(scn), "--grid", "controller.rho=5", "--jobs", jobs, "--out", out]
        assert "--jobs" in refused(argv, capsys, tmp_path)


# --- read commands validate what they read ------------------------------------------


def test_inspect_and_plot_refuse_files_that_are_not_a_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cases = {
        "other.json": ('{"name": "x", "values": [1, 2]}', "not a metrics file (no 'scenario')"),
        "list.json": ("[1, 2, 3]", "the top level is a list"),
        "text.json": ("hello", "not a metrics file (not JSON"),
        "typed.json": ('{"scenario": "s", "status": 3, "rmse": {}}', "'status' is a int"),
        "arrays.json": (
            '{"scenario": "s", "status": "ok", "rmse": {}, "arrays": "s.rrd"}',
            "arrays: 's.rrd' is not an .npz",
        ),
        "fake.npz": ("not a zip", "not a run's arrays file"),
    }
    for name, (text, needle) in cases.items():
        p = write(tmp_path, text, name)
        if name.endswith(".json") and name != "arrays.json":
            assert needle in refused(["inspect", str(p)], capsys, tmp_path)
        line = refused(["plot", str(p), "--out", str(tmp_path / "png")], capsys, tmp_path)
        if name != "typed.json":
            assert str(p) in line and needle in line, line


def test_plot_refuses_a_file_as_its_out_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scn = write(tmp_path, GOOD, "good.yaml")
    rc, _, err = call(["run", str(scn), "--out", str(tmp_path / "out")], capsys)
    assert rc == 0, err
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    line = refused(
        ["plot", str(tmp_path / "out" / "good.json"), "--out", str(a_file)], capsys, tmp_path
    )
    assert f"--out {a_file}: is a file" in line
