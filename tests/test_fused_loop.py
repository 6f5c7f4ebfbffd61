"""The fused loop (harness/fused.py): which runs take it, that it compiles nothing inside a
run, and that it gives the stage loop's arrays bit for bit where the compiled-path test does
not look (a run stopped by a signal part-way). tests/test_compiled_path.py compares every
shipped scenario with the reference path, fused or not."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unimoto.controllers.compiled import fused as kernel
from unimoto.harness import compiled, fused
from unimoto.harness.loop import StopFlag
from unimoto.harness.plants.compiled import motorcycle_step, unicycle_step
from unimoto.harness.run import run
from unimoto.harness.scenario import load_named

ARRAYS = ("t", "x", "x_ref", "u", "u_ref", "vel", "x_hat", "P_hat", "x_prior", "z_meas",
          "vel_hat", "rho_used", "feasible", "P_ctrl", "A_lin", "B_lin", "at_limit")  # fmt: skip


class StopAfter(StopFlag):
    """A stop flag that reads as signal 2 from its `reads`-th reading on."""

    def __init__(self, reads: int) -> None:
        self._left = reads

    @property  # type: ignore[override]
    def signum(self) -> int | None:
        self._left -= 1
        return 2 if self._left < 0 else None

    @signum.setter
    def signum(self, value: int | None) -> None:  # a signal handler's write
        self._left = -1


@pytest.fixture(autouse=True)
def _compiled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(compiled.ENV, "1")


def test_the_loaded_kernels_have_the_one_signature_the_runs_use() -> None:
    for group in compiled.GROUPS:
        compiled.load(group)
    steps = (kernel.decide, motorcycle_step.control_step, unicycle_step.control_step)
    assert [len(f.signatures) for f in steps] == [1, 1, 1]
    for name in ("unicycle_circle", "motorcycle_lane_change", "unicycle_hinf_hinfkf"):
        out = run(scenario=load_named(name, ["duration=1.0"]), out_dir=None)
        assert "loop" in out.metrics["compiled_parts"], name
    assert [len(f.signatures) for f in steps] == [1, 1, 1]  # no compile inside a run


def test_apply_loads_the_kernels_of_the_path_a_run_takes() -> None:
    from unimoto.harness.build import build

    motorcycle = build(load_named("motorcycle_lane_change"), None)
    flat = build(load_named("unicycle_flat_circle_ekf"), None)
    unicycle = build(load_named("unicycle_circle"), None)
    assert compiled._groups(compiled.apply(motorcycle).setup) == ("motorcycle",)
    assert compiled._groups(compiled.apply(flat).setup) == ("stage",)
    assert compiled._groups(compiled.apply(unicycle).setup) == ("unicycle",)


@pytest.mark.parametrize("name", ["motorcycle_lane_change", "unicycle_circle"])
def test_the_mujoco_plants_run_compiled_on_the_compiled_path_only(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    scn = load_named(name, ["duration=0.5"])
    assert "plant" in run(scenario=scn, out_dir=None).metrics["compiled_parts"]
    monkeypatch.setenv(compiled.ENV, "0")
    assert run(scenario=scn, out_dir=None).metrics["compiled_parts"] == []


def test_a_failing_run_is_decided_by_the_stage_loop() -> None:
    out = run(scenario=load_named("motorcycle_xy_only"), out_dir=None)
    assert out.metrics["status"] == "diverged"
    assert "loop" not in out.metrics["compiled_parts"]
    assert "controller" in out.metrics["compiled_parts"]


def test_flatness_runs_on_the_stage_loop() -> None:
    out = run(scenario=load_named("unicycle_flat_circle_ekf", ["duration=0.5"]), out_dir=None)
    assert "loop" not in out.metrics["compiled_parts"]


@pytest.mark.parametrize("name", ["motorcycle_lane_change", "unicycle_circle"])
def test_a_stopped_run_matches_the_stage_loop(
    name: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    scn = load_named(name, ["duration=3.0"])
    a = run(scenario=scn, out_dir=None, stop=StopAfter(120))
    monkeypatch.setattr(fused, "eligible", lambda setup: False)
    b = run(scenario=scn, out_dir=None, stop=StopAfter(120))
    assert "loop" in a.metrics["compiled_parts"] and "loop" not in b.metrics["compiled_parts"]
    assert a.metrics["status"] == b.metrics["status"] == "interrupted"
    assert a.metrics["message"] == b.metrics["message"]
    for key in ARRAYS:
        va, vb = getattr(a.arrays, key), getattr(b.arrays, key)
        assert (va is None) == (vb is None), key
        if va is not None:
            assert va.shape == vb.shape and len(va) == 121, key
            np.testing.assert_array_equal(va, vb, err_msg=key)
    assert a.metrics["rmse"] == b.metrics["rmse"]
    assert a.metrics.get("observability") == b.metrics.get("observability")


def test_a_signal_in_the_refused_step_stops_the_rerun_where_the_stage_loop_would(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A signal that comes during the step the fused loop refuses: the stage loop's rerun
    honours it from the next step on (as a stage loop that got it then), not at t = 0."""
    scn = load_named("motorcycle_xy_only")
    plain = run(scenario=scn, out_dir=None)  # fails; the stage loop decides it
    flag, refused_after = StopFlag(), []
    original = fused.run_fused

    def refuse_with_a_signal(r: object, bar: object) -> object:
        try:
            return original(r, bar)  # type: ignore[arg-type]
        except fused.Refused:
            flag.signum = 2  # the signal arrives in the step the fused loop refuses
            refused_after.append(r.count)  # type: ignore[attr-defined]
            raise

    monkeypatch.setattr(fused, "run_fused", refuse_with_a_signal)
    out = run(scenario=scn, out_dir=None, stop=flag)
    assert refused_after and refused_after[0] > 1
    dt = 1.0 / scn.controller.rate_hz
    fail_step = round(plain.metrics["sim_time_s"] / dt)
    if fail_step < refused_after[0]:  # the failure comes first: the signal is moot
        assert out.metrics["status"] == plain.metrics["status"] == "diverged"
        assert out.metrics["sim_time_s"] == plain.metrics["sim_time_s"]
    else:
        assert out.metrics["status"] == "interrupted"
        assert out.metrics["sim_time_s"] == pytest.approx(refused_after[0] * dt)
