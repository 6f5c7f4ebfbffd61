"""`unimoto margin`: the bisection's bracket and its reproducibility, on a cheap case (a
lateral push on the MuJoCo robot, 0.5 s of it, interpreted backend)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from unimoto.harness.batch.margin import as_json, find_margin, table
from unimoto.harness.cli import main
from unimoto.models.errors import ScenarioError

KEY = "disturbance.perturbations.0.impulse.1"
CHEAP = ("duration=10.5", "initial_error={}")


def test_margin_is_bracketed_and_reproducible() -> None:
    kw = dict(seeds=[0], tol=0.2, ceilings={"y": 0.02}, overrides=CHEAP, backend="interpreted")
    m = find_margin("unicycle_push", KEY, 1.0, 200.0, **kw)  # type: ignore[arg-type]
    assert m.margin is not None and m.above is not None and m.bracketed and m.monotone
    by_value = {p.value: p for p in m.probes}
    # The margin passed, margin (1 + tol) was run and failed.
    assert by_value[m.margin].survived
    assert by_value[m.above].survived is False
    edge = [p for p in m.probes if p.value == pytest.approx(m.margin * 1.2, rel=1e-12)]
    assert len(edge) == 1 and not edge[0].survived  # margin (1 + tol) was run and failed
    # above: the lowest failure seen, no higher than the edge.
    assert m.above == min(p.value for p in m.probes if not p.survived) <= edge[0].value
    # Measured: 14.14 N s passes (late y RMSE 0.0176 m), 16.97 N s fails (0.0286 m).
    assert m.margin == pytest.approx(14.1421, rel=1e-4)
    again = find_margin("unicycle_push", KEY, 1.0, 200.0, **kw)  # type: ignore[arg-type]
    assert as_json(again) == as_json(m)


def test_a_stepped_margin_probes_whole_periods_and_brackets_by_one_step() -> None:
    """A latency takes whole control periods only: --step 0.01 bisects on the count, and
    the answer is k periods pass, k + 1 fail."""
    key, step = "disturbance.perturbations.0.delay", 0.01
    kw = dict(seeds=[2], ceilings={"x": 0.3}, overrides=("duration=10",),
              backend="interpreted", step=step)  # fmt: skip
    m = find_margin("unicycle_latency", key, 0.01, 0.64, **kw)  # type: ignore[arg-type]
    assert m.bracketed and m.monotone and m.margin is not None and m.above is not None
    for p in m.probes:  # every probe a whole number of periods
        assert abs(p.value / step - round(p.value / step)) < 1e-9
    assert round(m.above / step) == round(m.margin / step) + 1
    by_value = {p.value: p for p in m.probes}
    assert by_value[m.margin].survived and not by_value[m.above].survived
    # Measured: 20 periods pass (late x RMSE 0.193 m), 21 fail (5.79 m).
    assert round(m.margin / step) == 20
    with pytest.raises(ScenarioError, match="--step"):
        find_margin("unicycle_latency", key, 0.015, 0.64, **kw)  # type: ignore[arg-type]


def _threshold(monkeypatch: pytest.MonkeyPatch, survives: Any) -> list[float]:
    """Runs replaced by a rule on the probed value: `survives(v)` (the search alone)."""
    import unimoto.harness.batch.margin as mg

    seen: list[float] = []

    def fake(job: Any, calls: list[Any], jobs: int, stop: Any) -> list[dict[str, Any]]:
        v = float(calls[0][1][-2].partition("=")[2])
        seen.append(v)
        return [{"status": "ok" if survives(v) else "fell", "late_rmse": {}} for _ in calls]

    monkeypatch.setattr(mg, "run_all", fake)
    return seen


def test_the_smallest_survivor_is_bracketed_from_below(monkeypatch: pytest.MonkeyPatch) -> None:
    """--smallest (an ice patch's mu: survival grows with it): margin passes, margin /
    (1 + tol) fails, and the failure reported is the largest seen below the margin."""
    seen = _threshold(monkeypatch, lambda v: v >= 0.137)
    m = find_margin("unicycle_ice", "disturbance.perturbations.0.mu", 0.001, 1.0,
                    seeds=[0], tol=0.1, smallest=True)  # fmt: skip
    assert m.smallest and m.bracketed and m.monotone and m.margin is not None
    assert m.margin >= 0.137 and m.margin / 1.1 < 0.137 * (1 + 1e-12)
    assert m.above == max(v for v in seen if v < 0.137) and m.above < 0.137
    assert m.margin / 1.1 == pytest.approx(min(seen, key=lambda v: abs(v - m.margin / 1.1)))
    # With a step the probes are whole steps, and the answer 14 steps pass, 13 fail.
    seen.clear()
    m = find_margin("unicycle_latency", "disturbance.perturbations.0.delay", 0.01, 0.64,
                    seeds=[0], step=0.01, smallest=True)  # fmt: skip
    assert all(abs(v / 0.01 - round(v / 0.01)) < 1e-9 for v in seen) and m.bracketed
    assert (round(m.margin / 0.01), round(m.above / 0.01)) == (14, 13)  # type: ignore[operator]
    assert "margin: 0.14 passes, 0.13 fails" in table(m)
    _threshold(monkeypatch, lambda v: True)
    low = find_margin("unicycle_ice", "disturbance.perturbations.0.mu", 0.001, 1.0,
                      seeds=[0], smallest=True)  # fmt: skip
    assert low.margin == 0.001 and low.above is None and "at most 0.001" in table(low)


def test_margin_refuses_a_key_the_scenario_has_not(tmp_path: Path) -> None:
    code = main(["margin", "unicycle_push", "--vary", "disturbance.perturbations.3.start",
                 "--range", "1", "2", "--out", str(tmp_path)])  # fmt: skip
    assert code == 2 and not list(tmp_path.iterdir())


def test_margin_cli_writes_its_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["--seeds", "1", "--set", "duration=10.2", "--backend", "interpreted"]
    code = main(["margin", "unicycle_push", "--vary", KEY, "--range", "1", "2", *args,
                 "--out", str(tmp_path)])  # fmt: skip
    assert code == 0
    assert "margin: at least 2" in capsys.readouterr().out
    (js,) = tmp_path.glob("*.json")
    data = json.loads(js.read_text())
    assert data["margin"] == 2.0 and data["above"] is None
    assert [p["value"] for p in data["probes"]] == [1.0, 2.0]


def test_margin_on_ray_gives_the_local_table(quiet_ray: Any) -> None:
    """The same bisection with a probe's two seeds as Ray tasks and on two local processes:
    the same probes, statuses and late RMSEs, the same bracket; the Ray it started is shut
    down."""
    kw = dict(seeds=[0, 1], tol=0.5, overrides=CHEAP, backend="interpreted", jobs=2)
    local = find_margin("unicycle_push", KEY, 1.0, 20.0, **kw)  # type: ignore[arg-type]
    ray_m = find_margin("unicycle_push", KEY, 1.0, 20.0, pool="ray", **kw)  # type: ignore[arg-type]
    assert not quiet_ray.is_initialized()
    assert as_json(ray_m) == as_json(local)
    assert len(local.probes) >= 2
