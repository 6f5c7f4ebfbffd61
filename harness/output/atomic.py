"""Atomic file writes: write under a temporary name beside the target, then rename.

A crash or an interrupt never leaves a half-written file under the final name;
a file already there stays untouched until the new one is complete.

The temporary name is unique per call and carries the writer's process id,
`.<name>.<pid>-<random>.part` (created with O_EXCL beside the target, like
`tempfile.mkstemp`, but with the permissions the umask gives a new file), so two
processes writing the same target never share one: each writes its own file whole,
and the last rename wins. A process killed with SIGKILL leaves its `.part` behind;
`remove_stale_parts` clears those of one target whose writer is gone.
"""

from __future__ import annotations

import os
import re
import secrets
import time
from collections.abc import Callable
from pathlib import Path

from unimoto.models.errors import ScenarioError

PART_SUFFIX = ".part"
# A .part file not modified for this long [s] is stale even if its writer's process id
# is in use again (a run writes its outputs in seconds).
STALE_AFTER_S = 600.0
# Free space [bytes] below which an output folder is refused before a run.
MIN_FREE_BYTES = 1 << 20
_TAG = re.compile(r"(\d+)-[0-9a-f]{8}")


def temp_path(path: Path) -> Path:
    """A new, empty temporary file beside `path`, owned by the caller."""
    while True:
        tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}{PART_SUFFIX}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


def part_writer(candidate: Path, path: Path) -> int | None:
    """The process id that wrote `candidate` if it is a temporary file of `path`, else None."""
    name, prefix = candidate.name, f".{path.name}."
    if candidate.parent != path.parent or not name.startswith(prefix):
        return None
    if not name.endswith(PART_SUFFIX):
        return None
    tag = _TAG.fullmatch(name[len(prefix) : -len(PART_SUFFIX)])
    return int(tag.group(1)) if tag else None


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def remove_stale_parts(path: Path) -> list[Path]:
    """Remove the temporary files of `path` whose writer is gone; returns those removed.

    Only `path`'s own temporary names (see `part_writer`); a file is stale when its
    writer's process no longer runs, or when it has not changed for STALE_AFTER_S. A
    writer still at work on the same name (another run of it) keeps its file.
    """
    removed: list[Path] = []
    now = time.time()
    try:
        entries = list(path.parent.iterdir())
    except OSError:
        return removed
    for p in entries:
        pid = part_writer(p, path)
        if pid is None:
            continue
        try:
            if not _alive(pid) or now - p.stat().st_mtime >= STALE_AFTER_S:
                p.unlink()
                removed.append(p)
        except OSError:
            continue  # gone already, or not ours to remove
    return removed


def write_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """Call `write(tmp)` to fill a fresh temporary file, then rename it to `path`."""
    tmp = temp_path(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: Path, text: str) -> None:
    write_atomic(path, lambda tmp: tmp.write_text(text))


def check_out_dir(path: Path, *, flag: str = "--out") -> None:
    """ScenarioError (one line, naming `flag` and the path) unless `path` can take outputs.

    `path` is an existing writable folder, or does not exist and its nearest existing
    ancestor is a writable folder (the writer creates it). Writability is tried by
    creating and removing a temporary file there, so a read-only file system is found
    too; a file system with less than MIN_FREE_BYTES free is refused. Nothing is left
    behind (a probe left by a check that was killed is removed by the next one).
    """
    path = Path(path)
    probe_dir = path
    while not probe_dir.exists():
        if probe_dir.is_symlink():
            raise ScenarioError(f"{flag} {path}: {probe_dir} is a broken link")
        parent = probe_dir.parent
        if parent == probe_dir:
            break
        probe_dir = parent
    if not probe_dir.is_dir():
        what = "is a file" if probe_dir == path else f"cannot be created: {probe_dir} is a file"
        raise ScenarioError(f"{flag} {path}: {what}, not a folder")
    try:
        remove_stale_parts(probe_dir / "probe")  # the probes of checks killed mid-way
        tmp = temp_path(probe_dir / "probe")
        tmp.unlink()
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        where = "" if probe_dir == path else f" (in {probe_dir})"
        raise ScenarioError(f"{flag} {path}: cannot write there{where}: {why}") from None
    try:
        st = os.statvfs(probe_dir)
    except OSError:
        return
    if st.f_bavail * st.f_frsize < MIN_FREE_BYTES:
        raise ScenarioError(f"{flag} {path}: no space left on its file system")
