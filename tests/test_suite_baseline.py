"""A baseline that is not what the suite expects is refused (exit 2, one line naming the
file and the field), before any run; a full disk under `suite --update` is one line, exit
1, and leaves the baseline as it was."""

from __future__ import annotations

import errno
import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest

from unimoto.harness.cli import main

GOOD = """\
vehicle: unicycle
duration: 0.5
plant: {kind: model, timestep: 0.001}
controller: {kind: hinf, rate_hz: 100}
"""


def _entry() -> dict[str, Any]:
    return {"status": "ok", "rmse": {"x": 1e-3, "y": 2e-3, "theta": 1e-3}}


def _tree(**entry: Any) -> dict[str, Any]:
    return {"tolerance": {"rtol": 0.1, "atol": 1e-5}, "scenarios": {"a": {**_entry(), **entry}}}


def _suite(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = int(exc.code or 0)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


BAD: list[tuple[str, Any, str]] = [
    ("entry a string", {"scenarios": {"a": "ok"}}, "scenarios.a: expected a mapping"),
    ("figure a string", _tree(rmse={"x": "0.001"}), 'scenarios.a.rmse.x: "0.001" is not a number'),
    ("figure NaN", _tree(rmse={"x": float("nan")}), "scenarios.a.rmse.x: nan is not a finite"),
    ("figure Infinity", _tree(estimation_rmse={"x": float("inf")}), "estimation_rmse.x: inf is"),
    ("figure a boolean", _tree(rmse={"x": True}), "scenarios.a.rmse.x: true is not a number"),
    ("ceiling a string", _tree(ceiling={"x": "3e-3"}), 'scenarios.a.ceiling.x: "3e-3" is not'),
    ("ceiling NaN", _tree(ceiling={"x": float("nan")}), "scenarios.a.ceiling.x: nan is not"),
    ("entry rtol a string", _tree(tolerance={"rtol": "0.2"}), "scenarios.a.tolerance.rtol:"),
    ("per-state atol NaN", _tree(tolerance={"per_state": {"x": {"atol": float("nan")}}}),
     "scenarios.a.tolerance.per_state.x.atol: nan is not a finite"),
    ("global rtol NaN", {**_tree(), "tolerance": {"rtol": float("nan")}}, "tolerance.rtol: nan"),
    ("global rtol negative", {**_tree(), "tolerance": {"rtol": -0.5}}, "rtol: -0.5 is negative"),
    ("status a number", _tree(status=1), "scenarios.a.status: expected a status"),
    ("compare not status", _tree(compare="rmse"), 'scenarios.a.compare: "rmse" is not "status"'),
    ("a misspelt key", _tree(ceilings={"x": 1.0}), "scenarios.a.ceilings: unknown key"),
    ("scenarios a list", {"scenarios": []}, "scenarios: expected a mapping"),
    ("an empty object", {}, "scenarios: missing (a baseline is a JSON object"),
    ("no scenarios", {"tolerance": {"rtol": 0.1}}, "scenarios: missing"),
]  # fmt: skip


@pytest.mark.parametrize(("tree", "needle"), [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_a_bad_baseline_is_one_line_naming_the_file_and_the_field(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], tree: Any, needle: str
) -> None:
    (tmp_path / "a.yaml").write_text(GOOD)
    baseline = tmp_path / "baseline.json"
    baseline.write_text(json.dumps(tree))  # NaN and Infinity as Python's json writes them
    out = tmp_path / "out"
    for update in ([], ["--update"]):
        argv = ["suite", str(tmp_path / "a.yaml"), "--baseline", str(baseline), "--out", str(out)]
        rc, stdout, err = _suite([*argv, *update], capsys)
        assert rc == 2, (stdout, err)
        assert len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"unimoto: error: {baseline}: ") and needle in err, err
        assert not out.exists()  # refused before any run


def test_the_shipped_baseline_passes_the_checks() -> None:
    from unimoto.harness import shipped
    from unimoto.harness.batch.baseline import read_baseline

    tree = read_baseline(shipped.baseline_path(), required=True)
    assert len(tree["scenarios"]) >= 20


def _folder(tmp_path: Path) -> Path:
    folder = tmp_path / "scenarios"
    folder.mkdir()
    (folder / "a.yaml").write_text(GOOD)
    return folder


def test_update_on_a_full_disk_is_one_line_and_leaves_the_baseline(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = _folder(tmp_path)
    baseline = tmp_path / "baseline.json"
    argv = ["suite", str(folder), "--baseline", str(baseline), "--update", "--out", str(tmp_path)]
    assert _suite(argv, capsys)[0] == 0
    before = baseline.read_bytes()
    real = Path.write_text

    def full(self: Path, text: str, *args: Any, **kw: Any) -> int:
        if self.name.startswith(".baseline.json."):  # half of it fits, then the disk is full
            real(self, text[: len(text) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, text, *args, **kw)

    monkeypatch.setattr(Path, "write_text", full)
    (folder / "a.yaml").write_text(GOOD.replace("duration: 0.5", "duration: 0.4"))
    rc, _, err = _suite(argv, capsys)
    assert rc == 1, err
    assert err.strip() == (
        f"unimoto: {baseline}: not updated, cannot write it (No space left on device); "
        "the file is as it was"
    )
    assert baseline.read_bytes() == before
    assert sorted(p.name for p in tmp_path.glob(".baseline.json*")) == []  # no .part left


def test_update_on_a_real_full_file_system(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The same on a 1 MiB tmpfs filled to the last byte (root only; skipped elsewhere)."""
    disk = tmp_path / "disk"
    disk.mkdir()
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip("cannot mount a tmpfs here (needs root and CAP_SYS_ADMIN)")
    try:
        folder = _folder(tmp_path)
        baseline = disk / "baseline.json"
        out = str(tmp_path / "out")
        argv = ["suite", str(folder), "--baseline", str(baseline), "--update", "--out", out]
        assert _suite(argv, capsys)[0] == 0
        before = baseline.read_bytes()
        fd = os.open(disk / "filler", os.O_WRONLY | os.O_CREAT)
        try:  # fill every block that is left
            while True:
                os.write(fd, b"\0" * 4096)
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
        finally:
            os.close(fd)
        (folder / "a.yaml").write_text(GOOD.replace("duration: 0.5", "duration: 0.4"))
        rc, _, err = _suite(argv, capsys)
        assert rc == 1, err
        assert len(err.strip().splitlines()) == 1 and "No space left on device" in err, err
        assert f"{baseline}: not updated" in err, err
        assert baseline.read_bytes() == before
        assert sorted(p.name for p in disk.iterdir()) == ["baseline.json", "filler"]
    finally:
        subprocess.run(["umount", str(disk)], capture_output=True)
