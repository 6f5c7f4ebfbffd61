"""Session checks: the tests exercise the installed `unimoto`, and it must be this checkout."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import unimoto

ROOT = Path(__file__).resolve().parents[1]
# The repository folders that the distribution maps into the `unimoto` namespace.
FOLDERS = {"api": "", "models": "models", "controllers": "controllers",
           "estimators": "estimators", "harness": "harness"}  # fmt: skip


def pytest_sessionstart(session: pytest.Session) -> None:
    """A strict editable install links each file: a module added since needs the install again."""
    pkg = Path(unimoto.__file__).parent
    if not (pkg / "__init__.py").is_symlink():
        return  # a wheel, or an editable install that maps folders (nothing to go stale)
    missing = [
        str(src.relative_to(ROOT))
        for folder, sub in FOLDERS.items()
        for src in (ROOT / folder).rglob("*.py")
        if not (pkg / sub / src.relative_to(ROOT / folder)).exists()
    ]
    if missing:
        pytest.exit(
            "the editable install predates " + ", ".join(missing[:5]) + ": run "
            "`python -m pip install -e '.[test]' -C editable_mode=strict` again",
            returncode=4,
        )


@pytest.fixture
def quiet_ray(monkeypatch: pytest.MonkeyPatch) -> Any:
    ray = pytest.importorskip("ray", reason="the Ray backend needs the extra unimoto[ray]")
    # Read by the raylet and workers the sweep starts: no usage report (no network here),
    # no uv probing, no Docker CPU warning.
    for var, val in {
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0",
        "RAY_DISABLE_DOCKER_CPU_WARNING": "1",
        "RAY_DEDUP_LOGS": "0",
    }.items():
        monkeypatch.setenv(var, val)
    if ray.is_initialized():
        ray.shutdown()
    yield ray
    if ray.is_initialized():  # the sweep shuts its own Ray down; make sure of it
        ray.shutdown()


def pytest_configure(config: pytest.Config) -> None:
    """No background compile from the tests' in-process runs.

    A cold `unimoto run` on the auto backend starts a detached process that compiles its
    step (harness/pipeline/warm.py): a core and about 1 GB for minutes, which would compete
    with the test workers and outlive the session. The tests that start the command line as
    a subprocess set CI=true, which starts none; the ones that call
    `unimoto.harness.cli.main` in this process (test_fuzz.py, test_cli.py) get the same here.
    """
    from unimoto.harness.pipeline import warm

    warm.start = lambda scn: False  # type: ignore[assignment]
