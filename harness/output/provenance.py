"""Where a number came from: the fingerprint of the software and machine that made it.

MuJoCo promises bit-identical results only for the same version on the same
architecture, and numpy / OpenBLAS pick their kernels by the CPU they find, so a
figure is reproducible exactly only where the fingerprint's ENVIRONMENT fields match:

  unimoto, python, mujoco, numpy, scipy, filterpy, rerun_sdk  (versions)
  platform  (system and machine, e.g. "Linux x86_64")
  numpy_simd  (the SIMD extensions numpy found on this CPU and dispatches to)
  blas  (library and version), blas_kernel  (the kernel OpenBLAS chose at run time:
    from threadpoolctl when it is installed, else asked of the loaded OpenBLAS, else the
    build configuration numpy reports, prefixed "build:")

The other fields say which code and which scenario ran and are not compared for
exactness: git_commit and git_dirty (from the checkout the package is imported from;
None when it is not a git checkout) and scenario_sha256 (of the resolved scenario YAML,
compared per scenario by the suite).
"""

from __future__ import annotations

import functools
import hashlib
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

ENVIRONMENT_FIELDS = (
    "unimoto",
    "python",
    "mujoco",
    "numpy",
    "scipy",
    "filterpy",
    "rerun_sdk",
    "platform",
    "numpy_simd",
    "blas",
    "blas_kernel",
)
_DISTRIBUTIONS = {
    "unimoto": "unimoto",
    "mujoco": "mujoco",
    "numpy": "numpy",
    "scipy": "scipy",
    "filterpy": "filterpy",
    "rerun_sdk": "rerun-sdk",
}


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def _blas() -> tuple[str | None, str | None]:
    """(library and version, kernel): threadpoolctl's view when available, else numpy's."""
    try:
        import numpy  # noqa: F401  (loads the BLAS that threadpoolctl inspects)
        from threadpoolctl import threadpool_info  # type: ignore[import-not-found]

        for lib in threadpool_info():
            if lib.get("user_api") == "blas":
                name = f"{lib.get('internal_api')} {lib.get('version')}"
                return name, lib.get("architecture")
    except ImportError:
        pass
    import numpy as np

    try:
        cfg: Any = np.show_config(mode="dicts")
        blas = cfg["Build Dependencies"]["blas"]
        name = f"{blas.get('name')} {blas.get('version')}"
        conf = blas.get("openblas configuration")
    except (KeyError, TypeError, ValueError):
        return None, None
    kernel = _openblas_corename()
    return name, kernel if kernel else (f"build: {conf}" if conf else None)


def _openblas_corename() -> str | None:
    """The kernel a loaded OpenBLAS chose at run time (what threadpoolctl reports as
    `architecture`), read from the library itself; None where that is not possible."""
    import ctypes
    import re

    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    for lib in sorted(set(re.findall(r"(/\S*openblas\S*\.so\S*)", maps))):
        try:
            handle = ctypes.CDLL(lib)
        except OSError:
            continue
        for sym in (
            "scipy_openblas_get_corename64_",
            "scipy_openblas_get_corename",
            "openblas_get_corename64_",
            "openblas_get_corename",
        ):
            fn = getattr(handle, sym, None)
            if fn is not None:
                fn.restype = ctypes.c_char_p
                out = fn()
                return out.decode() if isinstance(out, bytes) else None
    return None


def _simd() -> str | None:
    import numpy as np

    try:
        cfg: Any = np.show_config(mode="dicts")
        simd = cfg["SIMD Extensions"]
        return f"baseline {','.join(simd['baseline'])}; found {','.join(simd['found'])}"
    except (KeyError, TypeError, ValueError):
        return None


def _git(root: Path) -> tuple[str | None, bool | None]:
    """(commit, dirty) of the checkout at root, (None, None) when it is not one."""

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", "-C", str(root), *args],
                capture_output=True,
                text=True,
                timeout=10,
                check=True,
            )
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout

    # Only the package's own checkout: an install inside some other repository (a virtual
    # environment in a user's project) is not one.
    top = git("rev-parse", "--show-toplevel")
    if top is None or Path(top.strip()).resolve() != root.resolve():
        return None, None
    commit = git("rev-parse", "HEAD")
    if commit is None:
        return None, None
    status = git("status", "--porcelain", "--untracked-files=no")
    return commit.strip(), None if status is None else bool(status.strip())


def _package_root() -> Path:
    """The folder of the source tree this package is imported from (the checkout)."""
    import unimoto.harness

    return Path(unimoto.harness.__file__).resolve().parent.parent


@functools.cache
def environment() -> dict[str, str | None]:
    """The ENVIRONMENT fields of this process (computed once)."""
    blas, kernel = _blas()
    env: dict[str, str | None] = {k: _version(d) for k, d in _DISTRIBUTIONS.items()}
    env["python"] = platform.python_version()
    env["platform"] = f"{platform.system()} {platform.machine()}"
    env["numpy_simd"] = _simd()
    env["blas"] = blas
    env["blas_kernel"] = kernel
    return {k: env[k] for k in ENVIRONMENT_FIELDS}


@functools.cache
def checkout() -> tuple[str | None, bool | None]:
    """(git commit, dirty) of the checkout the package runs from (computed once)."""
    return _git(_package_root())


def scenario_hash(scenario_yaml: str) -> str:
    """SHA-256 (hex) of the resolved scenario YAML text."""
    return hashlib.sha256(scenario_yaml.encode("utf-8")).hexdigest()


def fingerprint(scenario_yaml: str | None = None) -> dict[str, str | bool | None]:
    """The full fingerprint: environment, git_commit, git_dirty, python_build and,
    when given the resolved scenario YAML, scenario_sha256."""
    commit, dirty = checkout()
    out: dict[str, str | bool | None] = dict(environment())
    out["python_build"] = sys.version.replace("\n", " ")
    out["git_commit"] = commit
    out["git_dirty"] = dirty
    if scenario_yaml is not None:
        out["scenario_sha256"] = scenario_hash(scenario_yaml)
    return out


def differing_fields(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """The ENVIRONMENT fields whose values differ between fingerprints a and b (a field
    missing from either counts as differing)."""
    return [k for k in ENVIRONMENT_FIELDS if k not in a or k not in b or a[k] != b[k]]
