"""numba's environment for this package, set before numba is imported: the optimization
level and the cache folder (NUMBA_OPT, NUMBA_CACHE_DIR: numba reads both once, when it is
imported).

models/__init__.py calls `choose_cache_dir` first thing, so whichever module of the
package a program imports first (models/primitives.py imports numba itself), numba starts
with these. The cache folder is named by a hash of the sources and the optimization
level, under the user cache folder; models/cache.py makes any install of the same sources
find it.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

# The folders that hold kernels (relative to the folder that holds models/, ...).
SOURCE_FOLDERS = (
    "models",
    "controllers",
    "estimators",
    "harness/plants",
    "harness/pipeline",
    "harness/gym",
)


def user_cache_dir() -> Path:
    """$XDG_CACHE_HOME/unimoto/numba, or ~/.cache/unimoto/numba."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "unimoto" / "numba"


def package_root() -> Path:
    """The folder holding models/, controllers/, ... (the source tree or the install)."""
    return Path(__file__).resolve().parents[1]


def sources_hash() -> str:
    """A short hash of every source file of the folders that hold kernels (their names and
    bytes)."""
    root = package_root()
    h = hashlib.sha256()
    for folder in SOURCE_FOLDERS:
        base = root / folder
        if not base.is_dir():
            continue
        for f in sorted(base.rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


# LLVM's optimization level for the compiled entries. Level 1 compiles the Riccati solver
# about 5x faster than numba's default 3 (measured: 38 s against 193 s for riccati.SOLVE on
# the 2-core machine) and runs it as fast; neither level reassociates floating point
# (numba sets no fast-math flags here), so both give the same numbers.
OPT_LEVEL = "1"


def choose_cache_dir() -> None:
    """NUMBA_OPT and NUMBA_CACHE_DIR (read when numba is imported) unless the user set them;
    the cache folder is named by the sources' hash and the optimization level."""
    os.environ.setdefault("NUMBA_OPT", OPT_LEVEL)
    if "NUMBA_CACHE_DIR" not in os.environ:
        name = f"{sources_hash()}-o{os.environ['NUMBA_OPT']}"
        os.environ["NUMBA_CACHE_DIR"] = str(user_cache_dir() / name)
