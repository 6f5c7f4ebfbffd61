"""What several test files need: the command line as a user runs it, Rerun's verifier, and
seeded random motorcycle operating points."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def cli(*args: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """`python -m unimoto ARGS` in a subprocess, as CI runs it (quiet, headless)."""
    env = {**os.environ, "CI": "true", "MPLBACKEND": "Agg"}
    return subprocess.run(
        [sys.executable, "-m", "unimoto", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )


def rrd_verify(path: Path) -> subprocess.CompletedProcess[str]:
    """`rerun rrd verify PATH` with the CLI that ships in rerun-sdk."""
    exe = shutil.which("rerun")
    assert exe is not None, "the rerun CLI from rerun-sdk is not on PATH"
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    return subprocess.run(
        [exe, "rrd", "verify", str(path)], capture_output=True, text=True, env=env, timeout=120
    )


def moto_point(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A motorcycle state (7,) and input (2,) at seeded random: speed 0.5-8 m/s."""
    x = rng.normal(size=7) * np.array([5, 5, 2, 0.3, 0.5, 1, 0.2])
    x[5] = rng.uniform(0.5, 8.0)
    return x, rng.normal(size=2)


# Tests that compile kernels (models/kernel.py) carry the `compile` mark: on a cold numba
# cache they take minutes. `python -m pytest` leaves them out (pyproject's addopts);
# `python -m pytest -m compile` runs them, and .ci/run runs both.
COMPILE = pytest.mark.compile
# The backends of a test that runs on both: the compiled one marked.
BACKENDS = [pytest.param("compiled", marks=COMPILE), "interpreted"]
