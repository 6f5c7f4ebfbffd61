"""Where numba keeps the compiled entries of this package, whatever folder it is installed in.

numba's own locator for NUMBA_CACHE_DIR names a cache sub-folder after a hash of the
source file's absolute folder, so a second install of the same sources (another venv,
another clone) compiles everything again. `PackageLocator` names it after the file's
path inside the package instead (models/kernel.py puts one cache folder per hash of all
the package's sources under the user cache folder), so any install of the same sources
finds the same compiled code.

A cache folder that cannot be written is still read when it already holds an index (a
warm cache made read-only); numba's locators refuse it and fall back to `__pycache__`
beside the sources, which fails in a read-only install.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from numba.core import caching, config

_ROOT = Path(__file__).resolve().parents[1]  # the folder holding models/, controllers/, ...


class PackageLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):  # type: ignore[misc, name-defined]
    """Cache path = NUMBA_CACHE_DIR / the source file's folder inside the package."""

    def __init__(self, py_func: Any, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        rel = Path(py_file).resolve().parent.relative_to(_ROOT)
        self._cache_path = os.path.join(str(getattr(config, "CACHE_DIR", "")), *rel.parts)

    def get_cache_path(self) -> str:
        return self._cache_path

    def ensure_cache_path(self) -> None:
        path = self.get_cache_path()
        try:
            os.makedirs(path, exist_ok=True)
            tempfile.TemporaryFile(dir=path).close()
        except OSError:
            if not any(f.endswith(".nbi") for f in _listdir(path)):
                raise  # neither writable nor warm: numba's next locator is tried

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> PackageLocator | None:
        if not getattr(config, "CACHE_DIR", ""):
            return None
        try:
            Path(py_file).resolve().relative_to(_ROOT)
        except ValueError:
            return None  # not a file of this package
        return super().from_function(py_func, py_file)  # type: ignore[no-any-return]


def _listdir(path: str) -> list[str]:
    try:
        return os.listdir(path)
    except OSError:
        return []


def install() -> None:
    """Put PackageLocator first in numba's list of locators (once)."""
    classes = caching.CacheImpl._locator_classes
    if PackageLocator not in classes:
        classes.insert(0, PackageLocator)
