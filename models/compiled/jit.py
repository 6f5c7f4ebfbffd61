"""The numba set-up every compiled kernel shares: where the disk cache lives, and `njit`.

The cache lives in a user cache folder, $XDG_CACHE_HOME/unimoto/numba (default
~/.cache/unimoto/numba), never beside the sources: an install folder may be read-only, and
an editable install's link tree is rebuilt (and its __pycache__ emptied) by every
reinstall. Inside it, one folder per hash of the kernel sources (KERNEL_PACKAGES): numba
checks only the file of the function it loads, not the files of the kernels it inlined, so
a change anywhere starts a fresh folder instead of loading a stale inlined callee.
NUMBA_CACHE_DIR is read when numba is imported, so this module sets it before importing
numba; a value the user set wins.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

KERNEL_PACKAGES = (
    "models/compiled",
    "controllers/compiled",
    "estimators/compiled",
    "harness/plants/compiled",
)


def user_cache_dir() -> Path:
    """$XDG_CACHE_HOME/unimoto/numba, or ~/.cache/unimoto/numba."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "unimoto" / "numba"


def sources_hash() -> str:
    """A short hash of every kernel source file (their names and bytes)."""
    root = Path(__file__).resolve().parents[2]  # the folder holding models/, controllers/, ...
    h = hashlib.sha256()
    for pkg in KERNEL_PACKAGES:
        for f in sorted((root / pkg).glob("*.py")):
            h.update(f"{pkg}/{f.name}".encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def _choose_cache_dir() -> None:
    if "NUMBA_CACHE_DIR" not in os.environ:
        os.environ["NUMBA_CACHE_DIR"] = str(user_cache_dir() / sources_hash())


_choose_cache_dir()

import numba  # noqa: E402  (after NUMBA_CACHE_DIR)


def cache_dir() -> str:
    """Where this process's kernels are cached ('' when numba caches beside the source)."""
    return str(getattr(numba.config, "CACHE_DIR", "") or "")


def njit(fn: Any) -> Any:
    """numba.njit with the disk cache on and fast-math off (results must match the
    reference implementation to 1e-12, so no reassociation)."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)
