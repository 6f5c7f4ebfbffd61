"""A user's plugin, in a folder outside the repository, through run, suite and sweep.

The plugin module is written to tmp_path and put on PYTHONPATH, as a user does; the
harness imports it by its "module:attribute" name in the CLI's process and in the
sweep's workers.
"""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import cli, rrd_verify
from unimoto.harness.output.arrays import load_arrays
from unimoto.harness.output.recording_read import read_column, read_text

PLUGIN = """\
import math

import numpy as np


class Track:
    '''Kanayama's law with gains k1 (along-track) and k2 (cross-track).'''

    def __init__(self, k1, k2, raise_at):
        self.k1, self.k2, self.raise_at = k1, k2, raise_at
        self.diagnostics = {}

    def reset(self, u0):
        self.diagnostics = {}

    def __call__(self, t, belief, ref):
        if self.raise_at is not None and t >= self.raise_at:
            raise RuntimeError("the plugin gave up")
        x, y, th = belief.x
        xr, yr, thr = ref.state(t)
        v_r, w_r = ref.input(t)
        c, s = math.cos(th), math.sin(th)
        ex = c * (xr - x) + s * (yr - y)
        ey = -s * (xr - x) + c * (yr - y)
        eth = (thr - th + math.pi) % (2 * math.pi) - math.pi
        self.diagnostics = {"e_x": ex, "e_y": ey}
        return np.array(
            [v_r * math.cos(eth) + self.k1 * ex,
             w_r + v_r * (self.k2 * ey + 2.0 * math.sqrt(self.k2) * math.sin(eth))]
        )


def make(ctx):
    p = ctx.params
    return Track(float(p.get("k1", 1.0)), float(p.get("k2", 4.0)), p.get("raise_at"))


NOT_CALLABLE = 3


def raises(ctx):
    raise ValueError("k1 must be positive")


def no_call(ctx):
    class Half:
        def reset(self, u0):
            pass

    return Half()
"""

SCENARIO = """\
name: NAME
vehicle: unicycle
duration: 6.0
seed: 0
plant: {kind: model, timestep: 0.001}
reference: {path: circle, speed: 1.0}
initial_error: {x: 0.3, y: -0.3, theta: 0.2}
controller:
  kind: plugin
  factory: FACTORY
  params: {k1: 2.0, k2: 3.0}
"""


@pytest.fixture
def user(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A user's folder: the plugin module on PYTHONPATH, and a scenario that names it."""
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "userplug.py").write_text(PLUGIN)
    rest = os.environ.get("PYTHONPATH")
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(lib), *([rest] if rest else [])]))
    return tmp_path


def _scenario(d: Path, name: str, factory: str = "userplug:make", extra: str = "") -> Path:
    p = d / f"{name}.yaml"
    p.write_text(SCENARIO.replace("NAME", name).replace("FACTORY", factory) + extra)
    return p


def _files(out: Path, name: str) -> list[Path]:
    return [out / f"{name}.{ext}" for ext in ("json", "npz", "rrd")]


def test_run_records_plugin_name_params_and_diagnostics(user: Path) -> None:
    scn = _scenario(user, "plug")
    out = user / "out"
    res = cli("run", str(scn), "--out", str(out), cwd=user)
    assert res.returncode == 0, res.stderr
    m = json.loads((out / "plug.json").read_text())
    assert m["status"] == "ok" and m["controller"] == "plugin"
    plugin = m["plugins"]["controller"]
    assert plugin["factory"] == "userplug:make"
    assert plugin["params"] == {"k1": 2.0, "k2": 3.0}
    assert plugin["diagnostics"] == ["e_x", "e_y"]
    shown = cli("inspect", str(out / "plug.json"), cwd=user)
    assert "controller: userplug:make k1=2.0,k2=3.0  estimator: none" in shown.stdout
    # The law converges: the late error is far below the 0.42 m start.
    assert m["late_rmse"]["x"] < 1e-2 and m["late_rmse"]["y"] < 1e-2
    # The recording carries the same record, and the diagnostics as series.
    rrd = out / "plug.rrd"
    assert rrd_verify(rrd).returncode == 0
    recorded = json.loads(read_text(rrd, "/docs/metrics"))
    assert recorded["plugins"]["controller"]["factory"] == "userplug:make"
    assert recorded["plugins"]["controller"]["params"] == {"k1": 2.0, "k2": 3.0}
    assert "userplug:make" in read_text(rrd, "/docs/scenario")
    arrays = load_arrays(out / "plug.npz")
    e_y = arrays.diagnostics["controller.e_y"]
    t_rec, v_rec = read_column(rrd, "/plugins/controller/e_y", "Scalars:scalars")
    ok = np.isfinite(e_y)
    np.testing.assert_allclose(t_rec, arrays.t[ok], atol=1e-9)
    np.testing.assert_allclose(v_rec, e_y[ok], rtol=0, atol=0)
    # e_y as the plugin saw it is the truth's cross-track error (no estimator runs).
    th = arrays.x[:, 2]
    d = arrays.x_ref[:, :2] - arrays.x[:, :2]
    cross = -np.sin(th) * d[:, 0] + np.cos(th) * d[:, 1]
    np.testing.assert_allclose(e_y[ok], cross[ok], atol=1e-12)


@pytest.mark.parametrize(
    ("factory", "needle"),
    [
        ("no_such_module_abc:make", "cannot import module 'no_such_module_abc'"),
        ("userplug:NOT_CALLABLE", "is not callable"),
        ("userplug:raises", "raised ValueError: k1 must be positive"),
        ("userplug:no_call", "returned a Half without __call__"),
    ],
)
def test_bad_factory_exits_2_one_line_no_files(user: Path, factory: str, needle: str) -> None:
    scn = _scenario(user, "bad", factory)
    out = user / "out"
    res = cli("run", str(scn), "--out", str(out), cwd=user)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert f"{scn}: controller.factory: " in lines[0] and needle in lines[0]
    assert not out.exists() or not any(out.iterdir())


def test_plugin_raising_at_3s_ends_the_run_with_three_files(user: Path) -> None:
    scn = _scenario(user, "raiser")
    out = user / "out"
    res = cli(
        "run", str(scn), "--out", str(out), "--set", "controller.params.raise_at=3.0", cwd=user
    )
    assert res.returncode == 1, res.stderr
    m = json.loads((out / "raiser.json").read_text())
    assert m["status"] == "plugin_error"
    assert m["failed_at_s"] == pytest.approx(3.0, abs=1e-9)
    assert "userplug:make" in m["message"] and "RuntimeError: the plugin gave up" in m["message"]
    assert m["message"].endswith("at t = 3.000 s")
    arrays = load_arrays(out / "raiser.npz")
    assert arrays.t[-1] == pytest.approx(3.0, abs=1e-9) and np.all(np.isfinite(arrays.x))
    assert rrd_verify(out / "raiser.rrd").returncode == 0
    assert json.loads(read_text(out / "raiser.rrd", "/docs/metrics"))["status"] == "plugin_error"


def test_suite_runs_the_plugin_and_records_it(user: Path) -> None:
    folder = user / "suite"
    folder.mkdir()
    _scenario(folder, "plug_a")
    base = user / "baseline.json"
    res = cli(
        "suite",
        str(folder),
        "--baseline",
        str(base),
        "--update",
        "--out",
        str(user / "o"),
        cwd=user,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    entry = json.loads(base.read_text())["scenarios"]["plug_a"]
    assert entry["status"] == "ok"
    assert entry["plugins"]["controller"] == {
        "factory": "userplug:make",
        "params": {"k1": 2.0, "k2": 3.0},
    }
    # Deterministic: a second suite run meets the baseline it just wrote.
    res = cli("suite", str(folder), "--baseline", str(base), "--out", str(user / "o2"), cwd=user)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "userplug:make" in res.stdout


def _sweep(user: Path, *backend: str) -> list[dict]:
    scn = _scenario(user, "swept")
    out = user / "sweep"
    res = cli(
        "sweep", str(scn), "--grid", "controller.params.k1=1,2,4", "--jobs", "2",
        *backend, "--out", str(out), cwd=user,
    )  # fmt: skip
    assert res.returncode == 0, res.stdout + res.stderr
    rows = json.loads((out / "sweep_swept.json").read_text())
    assert [r["controller.params.k1"] for r in rows] == [1, 2, 4]
    assert all(r["failure_rate"] == 0.0 for r in rows)
    runs = sorted(out.rglob("*.json"))
    params = sorted(
        json.loads(p.read_text())["plugins"]["controller"]["params"]["k1"]
        for p in runs
        if p.name != "sweep_swept.json"
    )
    assert params == [1, 2, 4]
    return rows


def test_sweep_on_the_process_pool_sweeps_plugin_params(user: Path) -> None:
    rows = _sweep(user)
    # k1 is the along-track gain: a larger one pulls the along-track error in faster.
    x = [r["rmse_x_mean"] for r in rows]
    assert len(set(x)) == 3


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_sweep_on_ray_sweeps_plugin_params(user: Path) -> None:
    rows_ray = _sweep(user, "--pool", "ray")
    assert len(rows_ray) == 3


EKF_PLUGIN = """\
from unimoto.estimators.ekf import EKF


def make(ctx):
    # What the harness's own EKF is built from, taken from the plugin's context only.
    return EKF(model=ctx.model, meas_std=ctx.sensors.state_noise_std,
               process_var=float(ctx.params["process_var"]))
"""


def test_estimator_plugin_equals_the_built_in_it_wraps(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The context carries what the built-in filter is given (model, noise per state), and
    # the loop drives a plugin estimator exactly as its own: the runs agree bit for bit.
    (tmp_path / "ekfplug.py").write_text(EKF_PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    import unimoto

    sets = ["duration=5", "plant.kind=model"]
    own = unimoto.run("unicycle_flat_circle_ekf", overrides=sets)
    plug = unimoto.run(
        "unicycle_flat_circle_ekf",
        overrides=[
            *sets,
            "estimator.kind=plugin",
            "estimator.factory=ekfplug:make",
            "estimator.params={process_var: 0.001}",
            # The switch to kind plugin drops the file's process_var (a key of the ekf).
        ],
    )
    assert plug.metrics["estimator"] == "plugin"
    assert plug.metrics["plugins"]["estimator"]["factory"] == "ekfplug:make"
    assert own.x_hat is not None and plug.x_hat is not None
    np.testing.assert_array_equal(plug.x_hat, own.x_hat)
    assert plug.metrics["estimation_rmse"] == own.metrics["estimation_rmse"]
