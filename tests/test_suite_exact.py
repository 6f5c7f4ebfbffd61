"""The suite compares exactly where the fingerprint matches the baseline's."""

from __future__ import annotations

from typing import Any

from unimoto.harness.batch.exactness import (
    EXACT_RTOL,
    exact_findings,
    exact_scenarios,
    fingerprint_lines,
)
from unimoto.harness.batch.suite import COMPARED, compare
from unimoto.harness.output.provenance import ENVIRONMENT_FIELDS, fingerprint

FP = {k: v for k, v in fingerprint().items() if k in ENVIRONMENT_FIELDS}


def baseline() -> dict[str, Any]:
    return {
        "fingerprint": dict(FP),
        "scenarios": {
            "circle": {
                "status": "ok",
                "scenario_sha256": "aa",
                "rmse": {"x": 2.4e-14, "y": 2.8e-4},
            }
        },
    }


def results(scale: float, *, numpy: str | None = None, sha: str = "aa") -> dict[str, Any]:
    fp = dict(FP, scenario_sha256=sha)
    if numpy is not None:
        fp["numpy"] = numpy
    return {
        "circle": {
            "status": "ok",
            "rmse": {"x": 2.4e-14 * scale, "y": 2.8e-4 * scale},
            "provenance": fp,
        }
    }


def findings(res: dict[str, Any], base: dict[str, Any]) -> list[str]:
    lines = [f.line() for f in compare(res, base)]
    return lines + [f.line() for f in exact_findings(res, base, COMPARED)]


def test_matching_fingerprint_makes_a_1e_6_change_a_regression() -> None:
    base = baseline()
    assert findings(results(1.0), base) == []
    for scale in (1 + 1e-6, 1 - 1e-6):  # either way
        lines = findings(results(scale), base)
        assert len(lines) == 2 and all("compared exactly" in s for s in lines)
    assert findings(results(1 + 0.1 * EXACT_RTOL), base) == []
    assert "every figure must match exactly" in fingerprint_lines(results(1.0), base)[0]


def test_differing_fingerprint_falls_back_to_the_tolerances() -> None:
    base = baseline()
    res = results(1 + 1e-6, numpy="0.0")
    assert findings(res, base) == []
    (line,) = fingerprint_lines(res, base)
    # in plain words: what differs, and what that means for the comparison
    assert "recorded with other versions of numpy" in line and "0.0 here" in line, line
    assert "compared with the tolerances" in line and "not exactly" in line, line
    cpu = results(1.0)
    cpu["circle"]["provenance"]["blas_kernel"] = "NoSuchKernel"  # not this machine's
    (line,) = fingerprint_lines(cpu, base)
    assert "recorded on another CPU kind (blas_kernel differs)" in line, line
    assert "'NoSuchKernel'" in fingerprint_lines(cpu, base, verbose=True)[1]
    # the tolerances still catch a real change
    assert findings(results(1.5, numpy="0.0"), base)


def test_a_changed_scenario_is_not_compared_exactly() -> None:
    base = baseline()
    assert exact_scenarios(results(1.0), base) == {"circle"}
    assert exact_scenarios(results(1.0, sha="bb"), base) == set()
    assert findings(results(1 + 1e-6, sha="bb"), base) == []


def test_a_baseline_without_fingerprint_is_compared_as_before() -> None:
    base = baseline()
    del base["fingerprint"]
    assert findings(results(1 + 1e-6), base) == []
    assert "does not record" in fingerprint_lines(results(1.0), base)[0]


def test_an_updated_baseline_records_the_fingerprint_and_the_hashes() -> None:
    from unimoto.harness.batch.suite import updated_baseline

    res = results(1.0, sha="cc")
    res["circle"]["path_rmse"] = {"cross_track": 1e-3}
    tree = updated_baseline(res, {"scenarios": {}})
    assert tree["fingerprint"] == FP
    entry = tree["scenarios"]["circle"]
    assert entry["scenario_sha256"] == "cc" and entry["path_rmse"] == {"cross_track": 1e-3}
    assert exact_scenarios(res, tree) == {"circle"}
