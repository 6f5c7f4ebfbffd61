"""The compiled path against the reference path (the pure-Python code) on every suite scenario.

Each shipped scenario (scenarios/*.yaml) runs twice in this process, UNIMOTO_COMPILED=0 and
=1. The metrics must agree to 1e-9 relative (every number but wall times and solve times)
with the same status and message, and the true state, input and estimate to 1e-9 (absolute
below 1, relative above) over the steps both runs reached. The runs are shortened to
SHORT_S seconds except the scenarios in FULL (the bench's two), to keep the test within
CI's time; a scenario that fails earlier is compared up to its failure.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from unimoto.harness import compiled, shipped
from unimoto.harness.run import run
from unimoto.harness.scenario import load_named

SCENARIOS = sorted(p.stem for p in shipped.scenarios_dir().iterdir() if p.suffix == ".yaml")
SHORT_S = 8.0
FULL = ("motorcycle_lane_change", "unicycle_circle")
RTOL = 1e-9
# Wall times and measured solve times differ by nature; the path keys say which path ran.
NOT_COMPARED = ("wall_time_s", "timing", "median_us", "path", "compiled_parts", "provenance")


def _leaves(d: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            if k not in NOT_COMPARED:
                out.update(_leaves(v, f"{prefix}{k}."))
    elif isinstance(d, list) and all(isinstance(v, (int, float)) for v in d):
        for i, v in enumerate(d):
            out[f"{prefix}{i}"] = v
    else:
        out[prefix[:-1]] = d
    return out


def _differs(a: Any, b: Any) -> bool:
    if isinstance(a, bool) or not isinstance(a, (int, float)):
        return bool(a != b)
    if not isinstance(b, (int, float)):
        return True
    if math.isnan(a) or math.isnan(b):
        return not (math.isnan(a) and math.isnan(b))
    return abs(a - b) > RTOL * max(abs(a), abs(b)) and a != b


def _run(name: str, out: Path, monkeypatch: pytest.MonkeyPatch, flag: str) -> Any:
    monkeypatch.setenv(compiled.ENV, flag)
    overrides = [] if name in FULL else [f"duration={SHORT_S}"]
    return run(scenario=load_named(name, overrides), out_dir=out / flag)


@pytest.fixture(scope="module", autouse=True)
def _kernels() -> None:
    compiled.warm()


@pytest.mark.parametrize("name", SCENARIOS)
def test_compiled_equals_reference(
    name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ref = _run(name, tmp_path, monkeypatch, "0")
    fast = _run(name, tmp_path, monkeypatch, "1")
    assert ref.metrics["path"] == "reference" and ref.metrics["compiled_parts"] == []
    assert fast.metrics["path"] == "compiled" or fast.metrics["controller"] == "none"
    lr, lf = _leaves(ref.metrics), _leaves(fast.metrics)
    assert set(lr) == set(lf)
    bad = {
        k: (lr[k], lf[k]) for k in lr if k not in ("recording", "arrays") and _differs(lr[k], lf[k])
    }
    assert not bad, f"{name}: {len(bad)} figures differ, e.g. {list(bad.items())[:4]}"
    a, b = ref.arrays, fast.arrays
    assert len(a.t) == len(b.t)
    for field in ("x", "u", "x_hat"):
        xa, xb = getattr(a, field), getattr(b, field)
        if xa is None:
            assert xb is None
            continue
        scale = np.maximum(np.abs(xa), 1.0)
        ok = np.isfinite(xa) & np.isfinite(xb)
        assert np.array_equal(ok, np.isfinite(xa)), f"{name}: {field} finite at other steps"
        worst = float(np.max(np.abs(xa - xb)[ok] / scale[ok], initial=0.0))
        assert worst <= RTOL, f"{name}: {field} differs by {worst:.2e}"
