"""Atomic file writes: write under a temporary name beside the target, then rename.

A crash or an interrupt never leaves a half-written file under the final name;
a file already there stays untouched until the new one is complete.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def temp_path(path: Path) -> Path:
    """The temporary name of `path` while it is being written: `.<name>.part`."""
    return path.with_name(f".{path.name}.part")


def write_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """Call `write(tmp)` to fill the temporary file, then rename it to `path`."""
    tmp = temp_path(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: Path, text: str) -> None:
    write_atomic(path, lambda tmp: tmp.write_text(text))
