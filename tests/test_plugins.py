"""The plugin contract: loading "module:attribute", the protocol checks, the run-time wrappers."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from unimoto.harness.plugins import (
    CONTROLLER_METHODS,
    ESTIMATOR_ATTRIBUTES,
    ESTIMATOR_METHODS,
    ControllerContext,
    DiagnosticSeries,
    PluginController,
    PluginError,
    PluginEstimator,
    build_controller_plugin,
    wrap_estimator,
)
from unimoto.models.belief import Belief
from unimoto.models.errors import ScenarioError
from unimoto.models.unicycle import unicycle_model

PLUGIN = """\
import numpy as np

class Good:
    def __init__(self, gain):
        self.gain = gain
        self.diagnostics = {}
    def reset(self, u0):
        self.u0 = np.array(u0)
    def __call__(self, t, belief, ref):
        self.diagnostics = {"t_seen": t, "gain": self.gain}
        if t >= 3.0 and self.gain < 0:
            raise RuntimeError("boom")
        return self.u0 * self.gain

class NoCall:
    def reset(self, u0):
        pass

def make(ctx):
    return Good(float(ctx.params.get("gain", 1.0)))

def make_no_call(ctx):
    return NoCall()

def make_raises(ctx):
    raise ValueError("gain must be\\npositive")

NOT_CALLABLE = 42
"""


@pytest.fixture
def ctx() -> ControllerContext:
    return ControllerContext(model=unicycle_model(), dt=0.01, params={"gain": 2.0})


@pytest.fixture
def plugin_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "userplug.py").write_text(PLUGIN)
    (tmp_path / "broken_at_import.py").write_text("raise ImportError('needs torch')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    yield tmp_path
    for name in ("userplug", "broken_at_import"):
        sys.modules.pop(name, None)


def test_protocol_members_are_the_checked_ones() -> None:
    # The static check (getattr_static, nothing called) covers exactly the Protocol's members.
    def members(proto: type) -> set[str]:
        return {n for n in vars(proto) if n == "__call__" or not n.startswith("_")}

    assert members(PluginController) == set(CONTROLLER_METHODS)
    assert members(PluginEstimator) == set(ESTIMATOR_METHODS + ESTIMATOR_ATTRIBUTES)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("no_such_module_xyz:make", "cannot import module 'no_such_module_xyz'"),
        ("broken_at_import:make", "importing 'broken_at_import' failed: ImportError: needs torch"),
        ("userplug:nothing", "module 'userplug' has no attribute 'nothing'"),
        ("userplug:NOT_CALLABLE", "is not callable (it is a int)"),
        ("userplug:make_raises", "raised ValueError: gain must be positive"),
        ("userplug:make_no_call", "returned a NoCall without __call__"),
        ("userplug", "is not of the form 'module:attribute'"),
    ],
)
def test_bad_factory_is_one_line_naming_file_and_field(
    plugin_dir: Path, ctx: ControllerContext, spec: str, needle: str
) -> None:
    with pytest.raises(ScenarioError) as err:
        build_controller_plugin(spec, ctx, source="scn.yaml")
    msg = str(err.value)
    assert msg.startswith("scn.yaml: controller.factory: ")
    assert needle in msg
    assert "\n" not in msg


def test_wrapped_controller_passes_input_and_diagnostics(
    plugin_dir: Path, ctx: ControllerContext
) -> None:
    c = build_controller_plugin("userplug:make", ctx, source="scn.yaml")
    c.reset(np.array([1.0, 0.5]))
    u = c(0.25, Belief.exact(np.zeros(3)), None)  # type: ignore[arg-type]
    np.testing.assert_array_equal(u, [2.0, 1.0])
    assert c.last_diagnostics == {"t_seen": 0.25, "gain": 2.0}
    assert np.isnan(c.info.rho_used) and c.info.feasible  # no info attribute: StepInfo()


def test_plugin_exception_names_plugin_method_and_time(plugin_dir: Path) -> None:
    ctx = ControllerContext(model=unicycle_model(), dt=0.01, params={"gain": -1.0})
    c = build_controller_plugin("userplug:make", ctx, source="scn.yaml")
    c.reset(np.array([1.0, 0.5]))
    c(2.99, Belief.exact(np.zeros(3)), None)  # type: ignore[arg-type]
    with pytest.raises(PluginError) as err:
        c(3.0, Belief.exact(np.zeros(3)), None)  # type: ignore[arg-type]
    assert err.value.method == "__call__" and err.value.plugin == "userplug:make"
    assert str(err.value) == "controller plugin userplug:make: __call__ raised RuntimeError: boom"


def test_wrong_input_shape_is_a_plugin_error(plugin_dir: Path, ctx: ControllerContext) -> None:
    c = build_controller_plugin("userplug:make", ctx, source="scn.yaml")
    c.reset(np.array([1.0, 0.5, 3.0]))
    with pytest.raises(PluginError, match=r"returned shape \(3,\), expected \(2,\)"):
        c(0.0, Belief.exact(np.zeros(3)), None)  # type: ignore[arg-type]


def test_estimator_check_does_not_evaluate_belief() -> None:
    class NotReset:
        def reset(self, x0: object, P0: object) -> Belief:
            self._b = Belief.exact(np.zeros(3))
            return self._b

        def predict(self, u: object, dt: float) -> Belief:
            return self._b

        def update(self, z: object, idx: object) -> Belief:
            return 3  # type: ignore[return-value]

        @property
        def belief(self) -> Belief:
            return self._b  # AttributeError before reset: the check must not call it

    e = wrap_estimator(NotReset(), name="x:y", n_states=3, where="f: estimator.factory")
    b = e.reset(np.zeros(3), np.eye(3))
    # The loop gets a copy of the plugin's belief, equal to it, sharing no memory with it.
    own = e.obj.belief
    assert e.belief is not own and np.array_equal(e.belief.x, own.x)
    assert not np.shares_memory(b.x, own.x) and not np.shares_memory(b.P, own.P)
    with pytest.raises(PluginError, match="update returned a int, not a Belief"):
        e.update(np.zeros(1), np.zeros(1, dtype=int))
    with pytest.raises(ScenarioError, match="without reset, predict, update, belief"):
        wrap_estimator(object(), name="x:y", n_states=3, where="f: estimator.factory")


def test_diagnostic_series_fill_nan_where_absent() -> None:
    d = DiagnosticSeries("controller", "x:y", n_samples=4)
    d.record(0, {"a": 1.0})
    d.record(2, {"a": 3.0, "b": -1.0})
    out = d.trimmed(3)
    np.testing.assert_array_equal(out["a"], [1.0, np.nan, 3.0])
    np.testing.assert_array_equal(out["b"], [np.nan, np.nan, -1.0])
