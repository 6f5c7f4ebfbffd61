"""The numba set-up every compiled kernel shares: where the disk cache lives, and `njit`.

numba keeps its cache beside the source (`__pycache__`). An install folder that is not
writable (a system site-packages) sends it to a user cache folder instead,
$XDG_CACHE_HOME/unimoto/numba (default ~/.cache/unimoto/numba). NUMBA_CACHE_DIR is read
when numba is imported, so this module sets it before importing numba; a value the user
set wins.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def user_cache_dir() -> Path:
    """$XDG_CACHE_HOME/unimoto/numba, or ~/.cache/unimoto/numba."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "unimoto" / "numba"


def _choose_cache_dir() -> None:
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    here = Path(__file__).resolve().parent
    if not os.access(here, os.W_OK):
        os.environ["NUMBA_CACHE_DIR"] = str(user_cache_dir())


_choose_cache_dir()

import numba  # noqa: E402  (after NUMBA_CACHE_DIR)


def cache_dir() -> str:
    """Where this process's kernels are cached ('' when numba caches beside the source)."""
    return str(getattr(numba.config, "CACHE_DIR", "") or "")


def njit(fn: Any) -> Any:
    """numba.njit with the disk cache on and fast-math off (results must match the
    reference implementation to 1e-12, so no reassociation)."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)
