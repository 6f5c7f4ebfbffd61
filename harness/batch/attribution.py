"""Warnings of a batch run, named by the run that raised them.

In a suite or a sweep many runs share one stderr (and, with --jobs, interleave on it):
a MuJoCo warning ("MuJoCo: Nan, Inf or huge value in CTRL ...", sent to the "mujoco"
logger by harness/plants/health.py) or a Python warning would not say which run it came
from. While `named(run)` is active both are prefixed with the run's name.
"""

from __future__ import annotations

import logging
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, TextIO

MUJOCO_LOGGER = "mujoco"


class _Prefix(logging.Filter):
    def __init__(self, name: str) -> None:
        super().__init__()
        self.run = name

    def filter(self, record: logging.LogRecord) -> bool:
        record.msg = f"{self.run}: {record.msg}"
        return True


@contextmanager
def named(run: str) -> Iterator[None]:
    """Prefix the MuJoCo log records and the Python warnings of this block with `run`."""
    log = logging.getLogger(MUJOCO_LOGGER)
    prefix = _Prefix(run)
    log.addFilter(prefix)

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        out: Any = file if file is not None else sys.stderr
        out.write(f"{run}: {category.__name__}: {message} ({filename}:{lineno})\n")

    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            yield
    finally:
        log.removeFilter(prefix)
