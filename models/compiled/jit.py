"""`njit` for the kernels not yet moved to the one source (models/kernel.py)."""

from __future__ import annotations

from typing import Any

import numba

from unimoto.models.kernel import cache_dir

__all__ = ["cache_dir", "njit"]


def njit(fn: Any) -> Any:
    """numba.njit with the disk cache on and fast-math off."""
    return numba.njit(cache=True, fastmath=False, error_model="numpy")(fn)
