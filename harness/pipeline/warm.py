"""Fill the disk cache with a scenario's compiled step, in a process of its own.

A run on the "auto" backend whose compiled step is not in the disk cache runs interpreted
(the same figures) and calls `start(scenario)`: a detached process then builds the same
scenario and compiles its step (`python -m unimoto.harness.pipeline.warm`, the scenario's
YAML on its standard input), so the next run of that kind of scenario starts compiled.
One such process runs at a time (a lock in the cache folder); a run that finds one busy
starts none, and so does a run under CI (CI=true: a machine whose cache is thrown away
gains nothing, and the compile would compete with the jobs for the CPU). Its output goes
to warm.log in the cache folder.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
from pathlib import Path

from unimoto.harness.scenario import Scenario, to_yaml
from unimoto.models.kernel import cache_dir

LOCK = "warm.lock"


def _folder() -> Path:
    path = Path(cache_dir())
    path.mkdir(parents=True, exist_ok=True)
    return path


def log_path() -> Path:
    """Where the background compile writes what it does."""
    return _folder() / "warm.log"


def busy() -> bool:
    """Whether a process is filling the cache now."""
    try:
        with open(_folder() / LOCK, "a") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(fh, fcntl.LOCK_UN)
    except OSError:
        return True  # a cache folder that cannot be written cannot be filled
    return False


def start(scn: Scenario) -> bool:
    """Start compiling the step of `scn` in a detached process (False: one is busy, or
    the cache cannot be written, or CI is set)."""
    if os.environ.get("CI", "").strip().lower() in ("1", "true", "yes") or busy():
        return False
    try:
        log = open(log_path(), "ab")  # noqa: SIM115  (handed to the child)
    except OSError:
        return False
    with log:
        proc = subprocess.Popen(
            [sys.executable, "-m", "unimoto.harness.pipeline.warm"],
            stdin=subprocess.PIPE,
            stdout=log,
            stderr=log,
            start_new_session=True,
            env={**os.environ, "NUMBA_CACHE_DIR": cache_dir()},
        )
    assert proc.stdin is not None
    proc.stdin.write(to_yaml(scn).encode())
    proc.stdin.close()
    return True


def main() -> int:
    """Compile the step of the scenario read from standard input (the lock held)."""
    from unimoto.harness.build import build
    from unimoto.harness.loop import _Loop
    from unimoto.harness.pipeline.step import STEP
    from unimoto.harness.scenario import parse_yaml, validate

    scn = validate(parse_yaml(sys.stdin.read()), source="<warm>")
    with open(_folder() / LOCK, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return 0
        loop = _Loop(scn, build(scn), "compiled", None)
        loop.start()
        STEP.compile(*loop.step_args())
    return 0


if __name__ == "__main__":
    sys.exit(main())
