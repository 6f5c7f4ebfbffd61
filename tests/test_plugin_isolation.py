"""A plugin cannot change the harness's record: what it writes into what it is handed stays in
its own copy.

Each case runs one law twice, once writing 1e6 into everything it was handed (the belief's
x, P and velocity, u0, the reference's arrays; for an estimator z, idx, u, x0 and P0) after
using it, once not; the recorded arrays and the metrics must be equal. Without the
protection the first case's recorded true velocity read 1e6 (issue 21): with no estimator
the belief's velocity was the recorded array itself.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import unimoto

SCRIBBLERS = '''\
import numpy as np

from unimoto.estimators.ekf import EKF

WRITES = {"controller": 0, "estimator": 0}


class Law:
    """Feedforward plus a pull towards the reference; `write`: then scribble on the inputs."""

    def __init__(self, write):
        self.write = write

    def reset(self, u0):
        self.u0 = np.array(u0)
        if self.write:
            u0[...] = 1e6

    def __call__(self, t, belief, ref):
        x_ref, u_ref = ref.state(t), ref.input(t)
        e = np.asarray(belief.x) - x_ref
        u = u_ref - np.array([0.5 * e[0], 0.5 * e[1] + 1.0 * e[2]])
        if self.write:
            belief.x[...] = 1e6
            belief.P[...] = 1e6
            if belief.velocity is not None:
                belief.velocity[...] = 1e6
            x_ref[...] = 1e6
            u_ref[...] = 1e6
            WRITES["controller"] += 1
        return u


class Filter:
    """The built-in EKF; `write`: then scribble on everything handed to it."""

    def __init__(self, ctx, write):
        self.ekf = EKF(model=ctx.model, meas_std=ctx.sensors.state_noise_std, process_var=0.001)
        self.write = write

    def reset(self, x0, P0):
        b = self.ekf.reset(np.array(x0), np.array(P0))
        if self.write:
            x0[...] = 1e6
            P0[...] = 1e6
        return b

    def predict(self, u, dt):
        b = self.ekf.predict(np.array(u), dt)
        if self.write:
            u[...] = 1e6
            WRITES["estimator"] += 1
        return b

    def update(self, z, idx):
        b = self.ekf.update(np.array(z), np.array(idx))
        if self.write:
            z[...] = 1e6
            idx[...] = 0
        return b

    @property
    def belief(self):
        return self.ekf.belief


def law(ctx):
    return Law(bool(ctx.params["write"]))


def filter_(ctx):
    return Filter(ctx, bool(ctx.params["write"]))
'''

# Figures that differ between two runs whatever they do: time, the plugin's own record.
# settings: the resolved scenario, which names the two plugins (their params differ).
UNCOMPARED = {"wall_time_s", "timing", "plugins", "provenance", "settings"}


@pytest.fixture
def scribblers(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    (tmp_path / "scribblers.py").write_text(SCRIBBLERS)
    monkeypatch.syspath_prepend(str(tmp_path))
    import scribblers  # type: ignore[import-not-found]

    yield scribblers
    sys.modules.pop("scribblers", None)


def _same_record(a: unimoto.Outcome, b: unimoto.Outcome) -> None:
    assert set(a.arrays) == set(b.arrays)
    for name in a.arrays:
        np.testing.assert_array_equal(a.arrays[name], b.arrays[name], err_msg=name)
    ma = {k: v for k, v in a.metrics.items() if k not in UNCOMPARED}
    mb = {k: v for k, v in b.metrics.items() if k not in UNCOMPARED}
    assert ma == mb


CONTROLLER = ["controller.kind=plugin", "controller.factory=scribblers:law"]


@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("unicycle_circle", ["estimator.kind=none"]),  # the belief holds the truth
        ("unicycle_flat_circle_ekf", []),  # the belief holds the EKF's estimate
    ],
)
def test_a_controller_writing_into_its_inputs_changes_nothing(
    scribblers: Any, scenario: str, sets: list[str]
) -> None:
    base = ["duration=3", "plant.kind=model", *sets, *CONTROLLER]
    clean = unimoto.run(scenario, overrides=[*base, "controller.params={write: false}"])
    dirty = unimoto.run(scenario, overrides=[*base, "controller.params={write: true}"])
    assert scribblers.WRITES["controller"] == 300  # it wrote at every step
    assert clean.status == dirty.status == "ok"
    _same_record(clean, dirty)
    assert np.max(np.abs(dirty.arrays["vel"])) < 10.0  # not the 1e6 it wrote


def test_an_estimator_writing_into_its_inputs_changes_nothing(scribblers: Any) -> None:
    base = ["duration=3", "plant.kind=model"]
    base += ["estimator.kind=plugin", "estimator.factory=scribblers:filter_"]
    clean = unimoto.run(
        "unicycle_flat_circle_ekf", overrides=[*base, "estimator.params={write: 0}"]
    )
    dirty = unimoto.run(
        "unicycle_flat_circle_ekf", overrides=[*base, "estimator.params={write: 1}"]
    )
    assert scribblers.WRITES["estimator"] == 300
    assert clean.status == dirty.status == "ok"
    _same_record(clean, dirty)
