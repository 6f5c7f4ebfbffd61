"""An .rrd file written whole or not at all, in bounded time.

rerun-sdk 0.41 writes a recording through its own threads: the Python calls hand data
to a batcher, a forwarding thread hands it to the file sink, and the file sink's writer
thread encodes it into the file. Three ways this went wrong on a full disk:

- The writer thread stops at the first failed write. `RecordingStream.flush()` then
  raises "File-writer thread shut down prematurely", which says nothing of the cause.
- The footer (the chunk manifest, written when the stream is disconnected) can fail
  alone: the writer only logs it and `disconnect()` returns as if all was well. The file
  was then renamed to its final name without a footer: whole-looking, not whole.
- Every wait inside the SDK is unbounded: `flush()` defaults to a timeout of 1e38 s,
  `disconnect()` swaps the file sink out with a flush of timeout `Duration::MAX`, the
  garbage collection of a stream (`RecordingStream.__del__`) flushes every recording
  without a timeout, and so does the SDK's exit handler (`rerun.rerun_shutdown`). These
  waits run in native code on the calling thread, so while one of them blocks, Python's
  signal handlers never run: a writer that stops answering (a stalled file system, an
  open() that blocks) hangs the process, deaf to SIGTERM and Ctrl-C. That was seen
  under load, 909 s until SIGKILL.

So here the SDK's calls run on a worker thread, and the calling thread waits for it in
short slices (signals are handled between them). The worker is given up on when the
file has not grown for `stall_s` seconds while it still runs (a write that makes
progress, however slow, is waited for), or for `full_stall_s` seconds when the disk is
full (the writer can block there instead of failing: a run waited the whole `stall_s`
for it before); a worker given up on is kept referenced, so that
no garbage collection flushes it, and the SDK's exit handler is unregistered, so that
the exit does not wait for it either. The file is renamed to its final name only when
the worker finished without an error and the file ends with a footer that accounts for
it (`has_footer`); otherwise the temporary file is removed and `RecordingError` (one
line: the file and the cause) is raised.
"""

from __future__ import annotations

import errno
import os
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path

from unimoto.harness.output.atomic import temp_path
from unimoto.models.errors import UnimotoError

# [s] the longest a recording's file may go without growing while its writer runs.
STALL_S = 60.0
# [s] the same on a full disk (under FULL_BELOW_BYTES free): the writer is then taken as
# blocked on it (the SDK's writer can block there instead of failing).
FULL_STALL_S = 5.0
# [s] how often the waiting thread looks at the worker and the file.
POLL_S = 0.1
# Below this many free bytes on the file system, a failed write is put down to a full disk.
FULL_BELOW_BYTES = 1 << 20

# The stream footer of an .rrd (rerun-sdk 0.41): manifest offset and length (u64 LE each),
# a checksum (u32), the magic b"RRF2" b"FOOT" and a version (u32); 32 bytes at the very end,
# right after the manifest it points to.
_FOOTER = struct.Struct("<QQI4s4sI")
_MAGIC = (b"RRF2", b"FOOT")

# Workers given up on: referenced for the life of the process, so that the garbage
# collector never runs their stream's unbounded flush (see the module docstring).
_ABANDONED: list[threading.Thread] = []


class RecordingError(UnimotoError, OSError):
    """The recording at `filename` could not be written whole (a full disk, a stalled
    writer); nothing was left under its name. An OSError too, so that code which treats
    a failing file system as such (errno ENOSPC, EIO, ETIMEDOUT) sees it as one."""

    def __str__(self) -> str:
        return f"{self.filename}: recording not written: {self.strerror}"


def has_footer(path: Path) -> bool:
    """True when the file ends with an .rrd stream footer whose manifest ends where the
    footer begins (a file cut short anywhere, or never finished, has none)."""
    try:
        with open(path, "rb") as fh:
            size = fh.seek(0, os.SEEK_END)
            if size < _FOOTER.size:
                return False
            fh.seek(size - _FOOTER.size)
            offset, length, _crc, magic, ident, _version = _FOOTER.unpack(fh.read(_FOOTER.size))
    except OSError:
        return False
    return (magic, ident) == _MAGIC and offset + length == size - _FOOTER.size


def _size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return -1


def _free_bytes(folder: Path) -> int | None:
    try:
        st = os.statvfs(folder)
    except OSError:
        return None
    return st.f_bavail * st.f_frsize


def _full(folder: Path) -> int | None:
    """The free bytes of `folder`'s file system when it is full (under FULL_BELOW_BYTES
    free), else None."""
    free = _free_bytes(folder)
    return free if free is not None and free < FULL_BELOW_BYTES else None


def _cause(error: BaseException | None, folder: Path) -> tuple[int, str]:
    """(errno, words) for a write that failed with `error` (None: no footer)."""
    free = _full(folder)
    if free is not None:
        return errno.ENOSPC, f"no space left on the device ({free} bytes free)"
    if isinstance(error, OSError) and error.errno is not None:
        return error.errno, error.strerror or str(error)
    if error is None:
        return errno.EIO, "the file has no footer (the writer did not finish it)"
    first = str(error).splitlines()[0] if str(error) else type(error).__name__
    return errno.EIO, f"the Rerun writer failed ({first})"


def _give_up(worker: threading.Thread) -> None:
    """Keep `worker` (and its stream) alive, and keep the SDK's exit handler, which
    would flush that stream without a timeout, from running at exit."""
    _ABANDONED.append(worker)
    from unimoto.harness.output.rerun_sdk import rr

    rr.unregister_shutdown()


def write_whole(
    path: Path,
    fill: Callable[[Path], None],
    *,
    stall_s: float = STALL_S,
    full_stall_s: float = FULL_STALL_S,
) -> None:
    """Call `fill(tmp)` on a worker thread to write an .rrd into a fresh temporary file
    beside `path`, then rename it to `path`.

    RecordingError when the writer fails (the SDK's RuntimeError, an OSError), stalls for
    `stall_s` seconds (`full_stall_s` on a full disk), or leaves a file without a footer;
    any other exception of `fill`
    (a bug, a geom the recording cannot draw) is raised as it was. Either way the
    temporary file is removed and a file already at `path` stays as it was.
    """
    path = Path(path)
    tmp = temp_path(path)
    failure: list[BaseException] = []

    def work() -> None:
        try:
            fill(tmp)
        except BaseException as exc:  # handed to the waiting thread, which raises
            failure.append(exc)

    worker = threading.Thread(target=work, name=f"rrd-writer {path.name}", daemon=True)
    try:
        worker.start()
        last_size, last_change = -1, time.monotonic()
        while True:
            worker.join(POLL_S)
            if not worker.is_alive():
                break
            size = _size(tmp)
            now = time.monotonic()
            if size != last_size:
                last_size, last_change = size, now
                continue
            idle = now - last_change
            if idle < min(stall_s, full_stall_s):
                continue
            free = _full(path.parent)
            if free is not None:  # a writer stuck on a full disk (it can block there)
                _give_up(worker)
                raise RecordingError(
                    errno.ENOSPC,
                    f"no space left on the device ({free} bytes free; the Rerun "
                    f"writer made no progress for {min(stall_s, full_stall_s):g} s)",
                    str(path),
                )
            if idle >= stall_s:
                _give_up(worker)
                raise RecordingError(
                    errno.ETIMEDOUT,
                    f"the Rerun writer made no progress for {stall_s:g} s "
                    f"({max(size, 0)} bytes written; a stalled file system?)",
                    str(path),
                )
        if failure:
            exc = failure[0]
            if not isinstance(exc, RuntimeError | OSError):
                raise exc  # not the writer's failure (a bad geom, a bug): as it was raised
            raise RecordingError(*_cause(exc, path.parent), str(path)) from None
        if not has_footer(tmp):
            raise RecordingError(*_cause(None, path.parent), str(path))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
