"""A plugin that misbehaves: it ends its own run with status plugin_error, or is refused when
it is built, and never changes what the harness records.

The cases of issue 21: a wrong signature (refused at build, exit 2, one line), sys.exit in
a step (plugin_error, exit 1, never exit 0 and never out of unimoto.run) and at import
(exit 2), complex, object and wrong-shape inputs, an estimator whose covariance is not
symmetric, not positive semidefinite or of the wrong shape, a plugin's traceback in the
metrics and on stderr, and a controller writing into what it is handed.
"""

from __future__ import annotations

import io
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import unimoto
from tests.helpers import cli
from unimoto.models.errors import ScenarioError

FAULTS = '''\
import sys

import numpy as np

from unimoto.estimators.ekf import EKF


class Feedforward:
    """The reference's feedforward, and a proportional pull on the position."""

    def reset(self, u0):
        self.u0 = u0

    def __call__(self, t, belief, ref):
        return np.asarray(ref.input(t))


class Returns(Feedforward):
    def __init__(self, value):
        self.value = value

    def __call__(self, t, belief, ref):
        u = np.asarray(ref.input(t))
        if t < 0.1:
            return u
        return self.value(u)


class ExitsInStep(Feedforward):
    def __init__(self, code):
        self.code = code

    def __call__(self, t, belief, ref):
        if t >= 0.2:
            sys.exit(self.code)
        return np.asarray(ref.input(t))


class RaisesAt(Feedforward):
    def __call__(self, t, belief, ref):
        table = [0.0, 1.0]
        if t >= 0.5:
            return table[7]  # LINE_OF_THE_RAISE
        return np.asarray(ref.input(t))


class ShortCall:
    def reset(self, u0):
        pass

    def __call__(self, t, belief):
        return np.zeros(2)


class BeliefMethod:
    def reset(self, x0, P0):
        pass

    def predict(self, u, dt):
        pass

    def update(self, z, idx):
        pass

    def belief(self):
        pass


class ResetWithoutP0:
    def reset(self, x0):
        pass

    def predict(self, u, dt):
        pass

    def update(self, z, idx):
        pass

    @property
    def belief(self):
        return None


class BadCovariance:
    """The built-in EKF, with its P made wrong by `spoil` from the 11th prediction on (the
    one of the step at t = 0.1 s)."""

    def __init__(self, ctx, spoil):
        self.ekf = EKF(model=ctx.model, meas_std=ctx.sensors.state_noise_std, process_var=0.001)
        self.spoil = spoil
        self.predictions = 0

    def _b(self, b):
        if self.predictions <= 10:
            return b
        return type(b)(b.x, self.spoil(np.array(b.P)), b.velocity)

    def reset(self, x0, P0):
        self.predictions = 0
        return self.ekf.reset(x0, P0)

    def predict(self, u, dt):
        self.predictions += 1
        return self._b(self.ekf.predict(u, dt))

    def update(self, z, idx):
        return self._b(self.ekf.update(z, idx))

    @property
    def belief(self):
        return self.ekf.belief


SPOILERS = {
    "asymmetric": lambda P: P + np.triu(np.ones_like(P), 1),
    "negative": lambda P: -P - np.eye(len(P)),
    "shape": lambda P: P[:2, :2],
}
RETURNS = {
    "complex": lambda u: u + 1j,
    "object": lambda u: [u[0], None],
    "shape": lambda u: np.append(u, 0.0),
    "ragged": lambda u: [u[0], [1.0, 2.0]],
    "list": lambda u: [float(u[0]), float(u[1])],
}


def returns(ctx):
    return Returns(RETURNS[ctx.params["what"]])


def exits(ctx):
    return ExitsInStep(ctx.params.get("code", 0))


def raises_at(ctx):
    return RaisesAt()


def short_call(ctx):
    return ShortCall()


def a_class(ctx):
    return Feedforward


def belief_method(ctx):
    return BeliefMethod()


def reset_without_p0(ctx):
    return ResetWithoutP0()


def bad_covariance(ctx):
    return BadCovariance(ctx, SPOILERS[ctx.params["spoil"]])
'''

SHORT = ["duration=1", "plant.kind=model"]


@pytest.fixture
def faults(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """The module `faults` on sys.path (in-process runs) and PYTHONPATH (the CLI's)."""
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "faults.py").write_text(FAULTS)
    (lib / "exits_at_import.py").write_text("import sys\nsys.exit(7)\n")
    monkeypatch.syspath_prepend(str(lib))
    rest = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(lib), *([rest] if rest else [])]))
    yield lib
    for name in ("faults", "exits_at_import"):
        sys.modules.pop(name, None)


def _controller(factory: str, **params: Any) -> list[str]:
    sets = ["controller.kind=plugin", f"controller.factory=faults:{factory}"]
    return [*sets, f"controller.params={json.dumps(params)}"]


def _estimator(factory: str, **params: Any) -> list[str]:
    sets = ["estimator.kind=plugin", f"estimator.factory=faults:{factory}"]
    return [*sets, f"estimator.params={json.dumps(params)}"]


# --- signatures and shapes are checked when the plugin is built -----------------------


@pytest.mark.parametrize(
    ("sets", "needle"),
    [
        (
            _controller("short_call"),
            "__call__(t, belief) cannot be called as __call__(t, belief, ref)",
        ),
        (_controller("a_class"), "returned the class Feedforward, not an instance"),
        (
            ["estimator.kind=plugin", "estimator.factory=faults:belief_method"],
            "belief is a method; the harness reads it as a value",
        ),
        (
            ["estimator.kind=plugin", "estimator.factory=faults:reset_without_p0"],
            "reset(x0) cannot be called as reset(x0, P0)",
        ),
    ],
)
def test_a_wrong_signature_is_refused_at_build(faults: Path, sets: list[str], needle: str) -> None:
    with pytest.raises(ScenarioError) as err:
        unimoto.run("unicycle_circle", overrides=[*SHORT, *sets])
    msg = str(err.value)
    assert "\n" not in msg and needle in msg, msg
    role = "estimator" if "estimator" in sets[0] else "controller"
    assert msg.startswith(f"unicycle_circle: {role}.factory: ")  # the source as given


def test_a_wrong_signature_exits_2_with_one_line_before_any_file(faults: Path) -> None:
    out = faults.parent / "out"
    sets = ["estimator.kind=plugin", "estimator.factory=faults:reset_without_p0"]
    argv = [a for s in [*SHORT, *sets] for a in ("--set", s)]
    res = cli("run", "unicycle_circle", *argv, "--out", str(out), cwd=faults.parent)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "reset(x0) cannot be called as reset(x0, P0)" in lines[0]
    assert not out.exists()


@pytest.mark.parametrize(
    ("what", "needle"),
    [
        ("complex", "returned complex values (dtype complex128), not real numbers"),
        ("object", "returned object values"),
        ("shape", "returned shape (3,), expected (2,)"),
        ("ragged", "that is not an array"),
    ],
)
def test_an_unusable_input_is_a_plugin_error(faults: Path, what: str, needle: str) -> None:
    out = unimoto.run("unicycle_circle", overrides=[*SHORT, *_controller("returns", what=what)])
    assert out.status == "plugin_error"
    assert needle in out.metrics["message"] and "at t = 0.100 s" in out.metrics["message"]
    assert out.metrics["failed_at_s"] == pytest.approx(0.1, abs=1e-12)
    assert np.all(np.isfinite(out.u[:10])) and np.isrealobj(out.u)


def test_a_list_of_floats_is_an_acceptable_input(faults: Path) -> None:
    listed = unimoto.run(
        "unicycle_circle", overrides=[*SHORT, *_controller("returns", what="list")]
    )
    none = unimoto.run("unicycle_circle", overrides=[*SHORT, "controller.kind=none"])
    assert listed.status == "ok"
    assert listed.rmse == none.rmse  # the same feedforward, as a list


# --- sys.exit -----------------------------------------------------------------------


@pytest.mark.parametrize("code", [0, 3, "bye"])
def test_sys_exit_in_a_step_ends_the_run_with_plugin_error(faults: Path, code: object) -> None:
    # Through the API: the SystemExit does not leave unimoto.run.
    out = unimoto.run("unicycle_circle", overrides=[*SHORT, *_controller("exits", code=code)])
    assert out.status == "plugin_error"
    assert f"__call__ raised SystemExit: {code}" in out.metrics["message"]
    assert out.t[-1] == pytest.approx(0.2, abs=1e-12)


def test_sys_exit_0_in_a_step_exits_1_with_its_files(faults: Path) -> None:
    out = faults.parent / "out"
    argv = [a for s in [*SHORT, *_controller("exits", code=0)] for a in ("--set", s)]
    res = cli("run", "unicycle_circle", *argv, "--out", str(out), cwd=faults.parent)
    assert res.returncode == 1, (res.stdout, res.stderr)
    m = json.loads((out / "unicycle_circle.json").read_text())
    assert m["status"] == "plugin_error" and "SystemExit: 0" in m["message"]
    assert (out / "unicycle_circle.npz").is_file() and (out / "unicycle_circle.rrd").is_file()


def test_sys_exit_at_import_exits_2_with_one_line(faults: Path) -> None:
    out = faults.parent / "out"
    sets = ["controller.kind=plugin", "controller.factory=exits_at_import:make"]
    argv = [a for s in [*SHORT, *sets] for a in ("--set", s)]
    res = cli("run", "unicycle_circle", *argv, "--out", str(out), cwd=faults.parent)
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert "controller.factory: importing 'exits_at_import' failed: SystemExit: 7" in lines[0]
    assert not out.exists()
    with pytest.raises(ScenarioError, match="failed: SystemExit: 7"):
        unimoto.run("unicycle_circle", overrides=[*SHORT, *sets])


# --- the traceback ------------------------------------------------------------------


def test_a_plugin_exception_keeps_its_frames_in_the_metrics_and_on_stderr(faults: Path) -> None:
    line = next(i for i, t in enumerate(FAULTS.splitlines(), 1) if "LINE_OF_THE_RAISE" in t)
    out_dir = faults.parent / "out"
    argv = [a for s in [*SHORT, *_controller("raises_at")] for a in ("--set", s)]
    res = cli("run", "unicycle_circle", *argv, "--out", str(out_dir), cwd=faults.parent)
    assert res.returncode == 1, res.stderr
    m = json.loads((out_dir / "unicycle_circle.json").read_text())
    assert m["status"] == "plugin_error"
    assert m["message"] == (
        "controller plugin faults:raises_at: __call__ raised IndexError: list index out of "
        "range at t = 0.500 s"
    )
    tb = m["traceback"]
    assert tb["role"] == "controller" and tb["method"] == "__call__"
    assert tb["exception"] == "IndexError: list index out of range"
    last = tb["frames"][-1]
    assert last["file"] == str(faults / "faults.py") and last["line"] == line
    assert last["function"] == "__call__" and "table[7]" in last["code"]
    # No frame of the harness's wrapper; stderr shows the same frames, the table one line.
    assert not any(f["file"].endswith("plugins.py") for f in tb["frames"])
    assert f'File "{faults / "faults.py"}", line {line}, in __call__' in res.stderr
    status = [s for s in res.stdout.splitlines() if s.startswith("unicycle_circle: status")]
    assert len(status) == 1 and "IndexError" in status[0]


class _Writes(io.StringIO):
    """A stream that keeps each write call apart."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[str] = []

    def write(self, s: str) -> int:
        self.calls.append(s)
        return super().write(s)


def test_a_plugin_traceback_reaches_stderr_in_one_write(
    faults: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The frames and their newline in one write: a sweep's two workers share stderr, and
    print()'s separate newline let the other's status line run onto the last frame."""
    stream = _Writes()
    monkeypatch.setattr(sys, "stderr", stream)
    out = unimoto.run("unicycle_circle", overrides=[*SHORT, *_controller("raises_at")])
    assert out.status == "plugin_error"
    frames = [c for c in stream.calls if 'File "' in c]
    assert len(frames) == 1 and frames[0].startswith("unimoto: ") and frames[0].endswith("\n")
    assert "table[7]" in frames[0]


# --- the estimator's covariance -----------------------------------------------------


@pytest.mark.parametrize(
    ("spoil", "needle"),
    [
        ("asymmetric", "covariance P is not symmetric"),
        ("negative", "covariance P is not positive semidefinite (smallest eigenvalue -"),
        ("shape", "covariance P has shape (2, 2), expected (3, 3)"),
    ],
)
def test_a_bad_covariance_is_a_plugin_error(faults: Path, spoil: str, needle: str) -> None:
    sets = [*SHORT, *_estimator("bad_covariance", spoil=spoil)]
    out = unimoto.run("unicycle_circle", overrides=sets)
    assert out.status == "plugin_error", out.metrics["message"]
    message = out.metrics["message"]
    assert needle in message and "estimator plugin faults:bad_covariance: predict" in message
    assert out.metrics["failed_at_s"] == pytest.approx(0.1, abs=1e-9)
    assert "traceback" not in out.metrics  # nothing raised: the value was wrong
