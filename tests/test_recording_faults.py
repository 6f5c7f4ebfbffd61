"""Recording faults: a full disk while the .rrd is written, a footer that does not fit, a
writer that stops answering. One line, exit 1, never a hang, no partial file under a
final name. The disk-full cases mount a small tmpfs and skip where that is not
permitted (not root, or no mount in the container)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.helpers import ROOT, cli
from tests.test_record import METRICS, SCENARIO, make_arrays
from unimoto.harness.output.recording import write_recording
from unimoto.harness.output.recording_file import FULL_BELOW_BYTES, RecordingError, has_footer

# 40 s of the unicycle on the model plant: an .rrd of about 3 MB, a run of a few seconds.
LONG = """\
name: long_model_circle
vehicle: unicycle
duration: 40.0
seed: 0
plant: {kind: model, timestep: 0.001}
reference: {path: circle, speed: 1.0}
controller: {kind: hinf, rate_hz: 100}
"""


def _mount(where: Path, size: int) -> None:
    """A tmpfs of `size` bytes at `where`; skips the test where mounting is not permitted."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root")
    where.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
        capture_output=True,
        text=True,
    )
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.strip()}")


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A folder on a file system of 1.5 MB: room for the output checks (1 MiB free), not
    for a 3 MB recording."""
    where = tmp_path / "disk"
    _mount(where, 1_500_000)
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_disk_full_while_the_rrd_is_written_is_one_line_and_exit_1(
    small_disk: Path, tmp_path: Path
) -> None:
    scn = tmp_path / "long.yaml"
    scn.write_text(LONG)
    res = cli("run", str(scn), "--out", str(small_disk), cwd=tmp_path, timeout=300)
    assert res.returncode == 1, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr  # no traceback, none of the SDK's own log lines
    assert str(small_disk / "long_model_circle.rrd") in lines[0]
    assert "no space left" in lines[0]
    # Nothing under a final name, and no temporary file left behind.
    assert sorted(p.name for p in small_disk.iterdir()) == []


def _stuck_writer(chunk: bytes, until_full: bool) -> object:
    """A fill that writes `chunk` (until the disk is full, with until_full), then blocks
    as a writer stuck on a full disk does (for 5 s, then the daemon thread ends)."""
    import threading

    def fill(tmp: Path) -> None:
        with open(tmp, "wb", buffering=0) as f:
            try:
                while True:
                    f.write(chunk)
                    if not until_full:
                        break
            except OSError:
                pass
            threading.Event().wait(5.0)

    return fill


def test_a_writer_stalled_on_a_full_disk_says_so(small_disk: Path, tmp_path: Path) -> None:
    """The SDK's writer can block on a full disk instead of failing: the stall's error
    then names the full disk (errno ENOSPC); a stall with room left stays a stall
    (ETIMEDOUT). Either way nothing is left under the final name or the temporary one."""
    import errno

    from unimoto.harness.output.recording_file import write_whole

    target = small_disk / "run.rrd"
    with pytest.raises(RecordingError) as full:
        write_whole(target, _stuck_writer(b"x" * 65536, True), stall_s=0.5)  # type: ignore[arg-type]
    assert full.value.errno == errno.ENOSPC and "no space left" in str(full.value)
    assert sorted(p.name for p in small_disk.iterdir()) == []
    roomy = tmp_path / "run.rrd"
    with pytest.raises(RecordingError) as stalled:
        write_whole(roomy, _stuck_writer(b"x" * 10, False), stall_s=0.5)  # type: ignore[arg-type]
    assert stalled.value.errno == errno.ETIMEDOUT and "no progress for 0.5 s" in str(stalled.value)
    assert not roomy.exists() and not [p for p in tmp_path.iterdir() if ".part" in p.name]


def test_a_writer_stalled_on_a_full_disk_is_given_up_before_the_stall_limit(
    small_disk: Path,
) -> None:
    """On a full disk the writer is given up on after full_stall_s, not the whole stall_s
    (the .rrd of a run on a full disk waited 60 s for it): a writer stuck for 5 s with
    full_stall_s 0.3 s raises ENOSPC within a second or two, long before its 60 s."""
    import errno

    from unimoto.harness.output.recording_file import write_whole

    t0 = time.monotonic()
    with pytest.raises(RecordingError) as full:
        write_whole(
            small_disk / "run.rrd",
            _stuck_writer(b"x" * 65536, True),  # type: ignore[arg-type]
            stall_s=60.0,
            full_stall_s=0.3,
        )
    assert time.monotonic() - t0 < 3.0
    assert full.value.errno == errno.ENOSPC and "no progress for 0.3 s" in str(full.value)
    assert sorted(p.name for p in small_disk.iterdir()) == []


def test_a_footer_that_does_not_fit_leaves_no_file(tmp_path: Path) -> None:
    """The data fit, the footer (the chunk manifest) does not: the SDK only logs that, and
    a file without a footer used to be renamed to its final name."""
    a = make_arrays(20000, seed=3)
    probe = tmp_path / "probe.rrd"
    write_recording(probe, a, scenario_yaml=SCENARIO, metrics=METRICS)
    assert has_footer(probe)
    size = probe.stat().st_size
    manifest = int.from_bytes(probe.read_bytes()[-24:-16], "little")  # its length
    assert manifest > 64 * 1024  # the footer needs pages the disk will not have
    disk = tmp_path / "disk"
    _mount(disk, size - manifest // 2)
    try:
        target = disk / "run.rrd"
        with pytest.raises(RecordingError, match="recording not written: no space left") as err:
            write_recording(target, a, scenario_yaml=SCENARIO, metrics=METRICS)
        assert err.value.filename == str(target)
        assert list(disk.iterdir()) == []
    finally:
        subprocess.run(["umount", "-l", str(disk)], capture_output=True)


def test_has_footer_refuses_a_file_cut_short(tmp_path: Path) -> None:
    path = tmp_path / "run.rrd"
    write_recording(path, make_arrays(200), scenario_yaml=SCENARIO, metrics=METRICS)
    whole = path.read_bytes()
    assert has_footer(path)
    for cut in (1, 32, len(whole) // 2):
        path.write_bytes(whole[:-cut])
        assert not has_footer(path), cut
    path.write_bytes(whole + b"\0")
    assert not has_footer(path)


# A writer that never comes back: the temporary file is a FIFO with no reader, so the
# SDK's file writer blocks in open() in native code, as a stalled file system would.
_STALLED = """\
import os, signal, sys
from pathlib import Path
import unimoto.harness.output.recording_file as rf
from unimoto.harness import run as run_mod
from unimoto.harness.output.recording import write_recording
from tests.test_record import METRICS, SCENARIO, make_arrays

def fifo(path):
    tmp = path.with_name(f".{path.name}.{os.getpid()}-00000000.part")
    os.mkfifo(tmp)
    return tmp

rf.temp_path = fifo
run_mod.install_signal_handlers()  # SIGTERM / SIGINT only set a flag, as in a run
print("writing", flush=True)
try:
    write_recording(Path(sys.argv[1]), make_arrays(300), scenario_yaml=SCENARIO,
                    metrics=METRICS, stall_s=float(sys.argv[2]))
except rf.RecordingError as exc:
    print(f"unimoto: {exc}", file=sys.stderr)
    sys.exit(1)
"""


def test_a_stalled_writer_is_given_up_on_and_the_process_exits(tmp_path: Path) -> None:
    script = tmp_path / "stalled.py"
    script.write_text(textwrap.dedent(_STALLED))
    target = tmp_path / "out" / "run.rrd"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    t0 = time.monotonic()
    proc = subprocess.Popen(
        [sys.executable, str(script), str(target), "3"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)  # taken (a flag) while the writer is stuck
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    elapsed = time.monotonic() - t0
    assert proc.returncode == 1, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(target) in lines[0], err
    assert "no progress for 3 s" in lines[0]
    assert elapsed < 30.0  # 3 s of stall, the start-up, and an exit that does not wait
    assert not target.exists() and list(target.parent.iterdir()) == []


def test_recording_error_is_one_line_and_an_os_error() -> None:
    exc = RecordingError(28, "no space left on the device (0 bytes free)", "/d/run.rrd")
    assert str(exc) == (
        "/d/run.rrd: recording not written: no space left on the device (0 bytes free)"
    )
    assert isinstance(exc, OSError) and exc.errno == 28
    assert FULL_BELOW_BYTES >= 1 << 20
