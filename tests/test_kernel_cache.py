"""numba's compiled-code cache (models/numba_env.py, models/cache.py, models/kernel.py):
the folder it takes whatever module is imported first, and an unreadable entry, said in
one line and compiled again (issue 21's kernel cache faults)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import COMPILE


@pytest.mark.parametrize(
    "first",
    ["unimoto.models.primitives", "unimoto.models.motorcycle", "unimoto.harness.bench.report"],
)
def test_numba_takes_the_package_cache_folder_whatever_is_imported_first(
    first: str, tmp_path: object
) -> None:
    """numba reads NUMBA_CACHE_DIR once, when it is imported: the models package sets it
    first (models/numba_env.py), so a program that imports a module importing numba
    before models/kernel.py (the bench did) still caches in the user cache folder, not
    in __pycache__ beside the sources (measured before: the bench's warm start compiled
    into one folder and looked in the other)."""
    import os
    import subprocess
    import sys

    code = (f"import {first}, numba; print(numba.config.CACHE_DIR); "
            "print(int(numba.config.OPT))")  # fmt: skip
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["XDG_CACHE_HOME"] = str(tmp_path)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=True).stdout.split()  # fmt: skip
    assert out[0].startswith(os.path.join(str(tmp_path), "unimoto", "numba", ""))
    assert out[1] == "1"


KERNEL_SCRIPT = """
import sys
from unimoto.models.kernel import entry

def twice(x):
    return 2.0 * x

E = entry(twice)
E.compile(1.0)
print(E.run("compiled")(3.0), E.cache_misses)
"""


@COMPILE
@pytest.mark.parametrize("damage", ["index", "data"])
def test_an_unreadable_kernel_cache_is_said_in_one_line_and_compiled_again(
    damage: str, tmp_path: Path
) -> None:
    """A cache index overwritten with garbage, or a truncated data file: the next run says
    so in one line on stderr, compiles again and gives the right result (exit 0); the run
    after it loads the fresh entry and says nothing (it was a traceback, exit 1)."""
    import os
    import subprocess
    import sys

    script = tmp_path / "k.py"
    script.write_text(KERNEL_SCRIPT)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")

    def run() -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                              env=env, timeout=300)  # fmt: skip

    first = run()
    assert first.returncode == 0 and first.stdout.split() == ["6.0", "1"], first.stderr
    files = list((tmp_path / "cache").rglob("*.nbi" if damage == "index" else "*.nbc"))
    assert files
    for f in files:
        f.write_bytes(b"garbage\n" if damage == "index" else f.read_bytes()[:40])
    second = run()
    assert second.returncode == 0 and second.stdout.split()[0] == "6.0", second.stderr
    lines = [ln for ln in second.stderr.splitlines() if "unreadable" in ln]
    assert len(lines) == 1 and "twice" in lines[0] and "Traceback" not in second.stderr
    third = run()
    assert third.returncode == 0 and third.stdout.split() == ["6.0", "0"], third.stderr
    assert "unreadable" not in third.stderr


# numba finds no folder it can write a function's cache to: what a read-only HOME (or
# XDG_CACHE_HOME) with a read-only install gives (measured as an unprivileged user: the
# run ended in numba's "RuntimeError: cannot cache function 'control_step': no locator
# available", exit 1). The sessions run as root, for whom nothing is read-only, so the
# locators are emptied instead: numba then raises that same error.
NO_LOCATOR = """
import sys
import unimoto.models.kernel  # its cache folder and locator first, then none
from numba.core import caching
caching.CacheImpl._locator_classes[:] = []
"""


def _without_locators(tmp_path: Path, body: str) -> subprocess.CompletedProcess[str]:
    script = tmp_path / "k.py"
    script.write_text(NO_LOCATOR + body)
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env.update(XDG_CACHE_HOME=str(tmp_path / "cache"), CI="true")
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          env=env, timeout=300, cwd=tmp_path)  # fmt: skip


def test_a_run_where_no_cache_can_be_written_runs_interpreted_and_says_so_once(
    tmp_path: Path,
) -> None:
    """`unimoto run` on the auto backend: status ok on the interpreted backend, exit 0,
    the reason in one line (once, though every entry of the run was asked), no traceback."""
    body = (
        "import json\n"
        "from unimoto.harness.cli import main\n"
        "rc = main(['run', 'unicycle_circle', '--set', 'duration=0.1', '--out', 'out'])\n"
        "m = json.load(open('out/unicycle_circle.json'))\n"
        "print('RESULT', rc, m['status'], m['backend'])\n"
    )
    done = _without_locators(tmp_path, body)
    result = done.stdout.splitlines()[-1].split()
    assert done.returncode == 0 and result == ["RESULT", "0", "ok", "interpreted"], done.stderr
    lines = [ln for ln in done.stderr.splitlines() if "cannot be cached" in ln]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert str(tmp_path / "cache") in lines[0]


@COMPILE
def test_a_kernel_where_no_cache_can_be_written_compiles_for_the_process(
    tmp_path: Path,
) -> None:
    """A compiled entry with no cache folder: compiled without the disk cache, the right
    result, the reason in one line (it was the RuntimeError's traceback)."""
    done = _without_locators(tmp_path, KERNEL_SCRIPT)
    assert done.returncode == 0 and done.stdout.split() == ["6.0", "1"], done.stderr
    lines = [ln for ln in done.stderr.splitlines() if "cannot be cached" in ln]
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert str(tmp_path / "cache") in lines[0]
