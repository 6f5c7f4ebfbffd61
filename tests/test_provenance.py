"""The fingerprint names the versions, the checkout and the scenario."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import scipy

from unimoto.harness.output.provenance import (
    ENVIRONMENT_FIELDS,
    checkout,
    differing_fields,
    fingerprint,
    scenario_hash,
)

ROOT = Path(__file__).resolve().parents[1]


def test_fingerprint_names_versions_and_the_scenario() -> None:
    fp = fingerprint("vehicle: unicycle\n")
    assert all(k in fp for k in ENVIRONMENT_FIELDS)
    assert fp["numpy"] == np.__version__ and fp["scipy"] == scipy.__version__
    assert fp["mujoco"] and fp["filterpy"] and fp["rerun_sdk"] and fp["blas"]
    assert fp["scenario_sha256"] == scenario_hash("vehicle: unicycle\n")
    assert scenario_hash("a: 1\n") != scenario_hash("a: 2\n")
    assert len(str(fp["scenario_sha256"])) == 64


def _toplevel_head(root: Path) -> str | None:
    """HEAD of the checkout whose top level is `root`, else None."""

    def git(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True)

    top = git("rev-parse", "--show-toplevel")
    if top.returncode != 0 or Path(top.stdout.strip()).resolve() != root.resolve():
        return None
    return git("rev-parse", "HEAD").stdout.strip()


def test_git_commit_is_the_checkout_head_of_the_imported_package() -> None:
    import unimoto

    # api/__init__.py of a checkout (through an editable install's link), or
    # site-packages/unimoto/__init__.py of a wheel, whose folder is no checkout's top level.
    root = Path(unimoto.__file__).resolve().parents[1]
    before = _toplevel_head(root)
    checkout.cache_clear()  # read once per process; others may commit while tests run
    fp = fingerprint()
    after = _toplevel_head(root)
    if before is None:
        assert fp["git_commit"] is None and fp["git_dirty"] is None
    else:
        assert fp["git_commit"] in {before, after}
        assert isinstance(fp["git_dirty"], bool)


def test_differing_fields_name_what_changed_and_ignore_the_code() -> None:
    a = fingerprint("a: 1\n")
    b = dict(a, numpy="0.0", git_commit="0" * 40, git_dirty=not a["git_dirty"])
    b["scenario_sha256"] = "x"
    assert differing_fields(a, b) == ["numpy"]
    assert differing_fields(a, a) == []
    c = {k: v for k, v in a.items() if k != "blas_kernel"}
    assert differing_fields(a, c) == ["blas_kernel"]
