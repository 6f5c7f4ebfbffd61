"""The fault and bad-input set: one runnable script of cases, each with its expectation.

Every class of fault that the bad-input contract covers (README.md, "Bad input and failed
runs"; docs/plugins.md; docs/usage.md) has cases here: scenario text, the Python API,
plugins, numeric extremes, run files, bad baselines, the kernel cache, a full disk,
signals, limits and the suite's output. Each case writes its files into a fresh temporary
folder, runs `unimoto ...` (or a `python -c` snippet for API cases) under a timeout, and
checks the contract's expectation: a FAIL is a finding. The tests in tests/ hold one case
of each class each; this script runs all of them, for a release or after a change to the
error paths.

Run it from the repository root, with the package installed in the interpreter used:

    CI=true XDG_CACHE_HOME=/tmp/cache python tests/fault_set.py --jobs 2
    python tests/fault_set.py -k baseline          # only the cases whose name has it

It prints one line per case (PASS / FAIL / SKIP, class, name; on FAIL what was seen),
a summary per class and in all, and exits 1 when a case failed. It is not collected by
pytest (the name is not test_*.py).

Prerequisites of some classes (a case without them is a SKIP, said why):
- the kernel-cache cases need a warm compiled cache: set UNIMOTO_COMPILED_CACHE to an
  XDG_CACHE_HOME folder filled by
  `CI=true XDG_CACHE_HOME=DIR unimoto run unicycle_circle --backend compiled`
  (minutes, once); each case works on a copy of it;
- the disk-full cases mount a tmpfs and the read-only cases run as the user nobody:
  both need root. nobody must be able to run the interpreter: where the venv's base
  python lives under a folder nobody cannot enter (/root), set UNIMOTO_NOBODY_PYTHON to
  a python nobody can run whose site-packages is this venv's (a copy of the base
  interpreter with a pyvenv.cfg).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 120.0  # a case's bound unless it says otherwise; a hang is a FAIL
_CACHE_VAR = os.environ.get("UNIMOTO_COMPILED_CACHE", "")  # see the text
COMPILED_CACHE = Path(_CACHE_VAR)
_EXE = Path(sys.executable).with_name("unimoto")
UNIMOTO = [str(_EXE)] if _EXE.exists() else [sys.executable, "-m", "unimoto"]
BACKEND_COMMANDS = {"run", "suite", "sweep", "margin"}

# Short runs on the paper's model as plant (a few seconds each).
BASE = """\
vehicle: unicycle
duration: {duration}
seed: 0
plant: {{kind: model, timestep: 0.001}}
reference: {{path: circle, speed: 1.0}}
initial_error: {{x: 0.05, y: -0.05, theta: 0.02}}
controller: {{kind: hinf, rate_hz: 100, r: 0.1, rho: 10.0, q: [10, 10, 10]}}
"""
SHORT = BASE.format(duration=0.1)
LONG = BASE.format(duration=600)  # a minute or more: stopped long before


class Fail(Exception):
    """A case's expectation did not hold."""


class Skip(Exception):
    """A case whose prerequisite is missing here (root, a compiled cache)."""


def need(cond: object, what: str) -> None:
    if not cond:
        raise Fail(what)


@dataclass
class Res:
    rc: int
    out: str
    err: str
    wall: float

    def err_lines(self) -> list[str]:
        return [s for s in self.err.splitlines() if s.strip()]

    def tail(self, n: int = 3) -> str:
        lines = self.err_lines() or [s for s in self.out.splitlines() if s.strip()]
        return " | ".join(lines[-n:])[-600:]

    def seen(self) -> str:
        return f"exit {self.rc}, stderr: {self.tail()!r}"


# The environment as the script was started: importing unimoto here (whole_run) sets
# NUMBA_CACHE_DIR in os.environ, which would point every later child at that cache.
_ENV0 = dict(os.environ)


def env_of(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {**_ENV0, "CI": "true", "MPLBACKEND": "Agg"}
    env.update(extra or {})
    return env


def unimoto(
    *args: str,
    cwd: Path,
    env: dict[str, str] | None = None,
    timeout: float = TIMEOUT_S,
    prefix: tuple[str, ...] = (),
    exe: list[str] | None = None,
) -> Res:
    """`unimoto ARGS` (interpreted backend for the commands that run, unless given)."""
    argv = list(args)
    if argv and argv[0] in BACKEND_COMMANDS and "--backend" not in argv:
        argv += ["--backend", "interpreted"]
    return sh([*prefix, *(exe or UNIMOTO), *argv], cwd=cwd, env=env, timeout=timeout)


def sh(
    argv: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = TIMEOUT_S
) -> Res:
    t0 = time.monotonic()
    try:
        p = subprocess.run(
            argv, cwd=cwd, env=env or env_of(), capture_output=True, text=True, timeout=timeout
        )
    except subprocess.TimeoutExpired as exc:
        raise Fail(f"hang: no exit within {timeout:.0f} s ({' '.join(argv[-6:])})") from exc
    return Res(p.returncode, p.stdout, p.stderr, time.monotonic() - t0)


def py(code: str, cwd: Path, env: dict[str, str] | None = None, timeout: float = TIMEOUT_S) -> Res:
    return sh([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, env=env, timeout=timeout)


def sets(*pairs: str) -> list[str]:
    return [a for p in pairs for a in ("--set", p)]


# --- checks -------------------------------------------------------------------------


def no_traceback(res: Res) -> None:
    need("Traceback" not in res.err and "Traceback" not in res.out, f"a traceback; {res.seen()}")


def one_line(res: Res, rc: int, *needles: str) -> str:
    """Exit `rc`, exactly one line on stderr holding each needle, no traceback."""
    no_traceback(res)
    need(res.rc == rc, f"expected exit {rc}; {res.seen()}")
    lines = res.err_lines()
    need(len(lines) == 1, f"expected one stderr line, got {len(lines)}; {res.seen()}")
    for n in needles:
        need(n in lines[0], f"stderr line does not name {n!r}: {lines[0][:400]!r}")
    return lines[0]


def nothing_in(folder: Path) -> None:
    """No output at all: the folder is absent or empty."""
    if folder.exists():
        left = sorted(p.name for p in folder.rglob("*"))
        need(not left, f"files were written: {left[:6]}")


def refused(res: Res, out: Path, *needles: str) -> None:
    """Bad input: exit 2, one line naming the needles, no output files."""
    one_line(res, 2, *needles)
    nothing_in(out)


def no_part(folder: Path) -> None:
    parts = [p.name for p in folder.rglob("*.part")] if folder.exists() else []
    need(not parts, f"temporary .part files left: {parts[:4]}")


def whole_run(out: Path, name: str, status: str | set[str]) -> dict[str, Any]:
    """The three files of a run, whole, and its status."""
    import numpy as np

    from unimoto.harness.output.recording_file import has_footer

    js, npz, rrd = (out / f"{name}.{e}" for e in ("json", "npz", "rrd"))
    need(js.is_file(), f"no {js.name} in {sorted(p.name for p in out.glob('*'))[:8]}")
    m = json.loads(js.read_text())
    want = {status} if isinstance(status, str) else status
    need(
        m.get("status") in want,
        f"status {m.get('status')!r}, expected {sorted(want)}: {m.get('message')!r}",
    )
    need(npz.is_file() and rrd.is_file(), "the .npz or the .rrd is missing")
    with np.load(npz) as a:
        need("t" in a.files and len(a["t"]) > 0, "the .npz has no time axis")
    need(has_footer(rrd), f"{rrd.name} has no footer (not whole)")
    no_part(out)
    return m


def write(folder: Path, files: dict[str, str | bytes]) -> None:
    for rel, text in files.items():
        p = folder / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(text, bytes):
            p.write_bytes(text)
        else:
            p.write_text(text)


# --- the case table -----------------------------------------------------------------


@dataclass
class Case:
    name: str
    cls: str
    fn: Callable[[Path], str | None]
    timeout: float = TIMEOUT_S  # documentation; the commands inside carry their own


CASES: list[Case] = []


def case(
    cls: str, name: str
) -> Callable[[Callable[[Path], str | None]], Callable[[Path], str | None]]:
    def add(fn: Callable[[Path], str | None]) -> Callable[[Path], str | None]:
        CASES.append(Case(name, cls, fn))
        return fn

    return add


# --- scenario text: exit 2, one line naming the file (or --set) and the field ----------

# (name, file text, extra args, what the line must name besides the file)
SCENARIO_TEXT: list[tuple[str, str | bytes, list[str], list[str]]] = [
    ("newline_in_name", SHORT + 'name: "a\\nb"\n', [], ["name"]),
    ("carriage_return_in_name", SHORT + 'name: "a\\rb"\n', [], ["name"]),
    ("newline_in_path", SHORT.replace("path: circle", 'path: "circle\\n"'), [], ["reference.path"]),
    ("unknown_top_key", SHORT + "bogus: 1\n", [], ["bogus"]),
    (
        "unknown_nested_key",
        SHORT.replace("timestep: 0.001", "timestep: 0.001, wheels: 3"),
        [],
        ["plant.wheels"],
    ),
    (
        "hinf_with_poles",
        SHORT.replace("q: [10, 10, 10]", "q: [10, 10, 10], poles: [-2, -3]"),
        [],
        ["controller.poles"],
    ),
    ("ekf_with_theta", SHORT + "estimator: {kind: ekf, theta: 0.3}\n", [], ["estimator.theta"]),
    (
        "plugin_with_rho",
        SHORT.replace("kind: hinf", 'kind: plugin, factory: "m:f"'),
        [],
        ["controller.", "unknown key for controller.kind plugin"],
    ),
    ("duration_is_text", SHORT.replace("duration: 0.1", "duration: abc"), [], ["duration"]),
    ("q_is_text", SHORT.replace("q: [10, 10, 10]", "q: ten"), [], ["controller.q"]),
    ("q_wrong_length", SHORT.replace("q: [10, 10, 10]", "q: [10, 10]"), [], ["controller.q"]),
    ("rate_is_bool", SHORT.replace("rate_hz: 100", "rate_hz: true"), [], ["controller.rate_hz"]),
    (
        "plant_is_list",
        SHORT.replace("plant: {kind: model, timestep: 0.001}", "plant: [model]"),
        [],
        ["plant"],
    ),
    ("duration_nan", SHORT.replace("duration: 0.1", "duration: .nan"), [], ["duration", "finite"]),
    ("duration_inexact", SHORT.replace("duration: 0.1", "duration: 0.1005"), [], ["duration"]),
    ("duplicate_key", SHORT + "duration: 0.2\n", [], ["duration"]),
    ("name_with_slash", SHORT + "name: a/b\n", [], ["name"]),
    ("vehicle_unknown", SHORT.replace("vehicle: unicycle", "vehicle: tricycle"), [], ["vehicle"]),
    ("nested_too_deep", SHORT + "extra: " + "{a: " * 20 + "1" + "}" * 20 + "\n", [], []),
    ("invalid_yaml", SHORT + "estimator: [ekf\n", [], []),
    ("empty_file", "", [], []),
    ("only_a_comment", "# nothing here\n", [], []),
    ("a_list_not_a_mapping", "- vehicle: unicycle\n", [], []),
    ("binary_file", bytes(range(256)) * 4, [], []),
    ("latin1_not_utf8", SHORT.encode() + "name: caf\xe9\n".encode("latin-1"), [], []),
]


def _scenario_text(
    text: str | bytes, args: list[str], fields: list[str]
) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        write(tmp, {"bad.yaml": text})
        res = unimoto("run", "bad.yaml", *args, "--out", "out", cwd=tmp)
        refused(res, tmp / "out", "bad.yaml", *fields)

    return run


for _n, _t, _a, _f in SCENARIO_TEXT:
    case("scenario", _n)(_scenario_text(_t, _a, _f))

# --set mistakes on the shipped scenario: the line must name the --set and the field.
SET_MISTAKES: list[tuple[str, list[str], list[str]]] = [
    (
        "set_value_wrong_type",
        ["controller.rho=abc"],
        ["--set controller.rho=abc", "controller.rho"],
    ),
    ("set_unknown_key", ["controller.bogus=1"], ["--set controller.bogus=1", "controller.bogus"]),
    ("set_without_equals", ["controller.rho"], ["--set", "controller.rho"]),
    ("set_invalid_yaml", ["controller.q=[1, 2"], ["--set", "controller.q"]),
    ("set_newline_in_name", ['name="a\\nb"'], ["--set", "name"]),
    ("set_other_kind_key", ["controller.poles=[-2, -3]"], ["--set", "controller.poles"]),
    ("set_index_out_of_range", ["controller.q.7=1"], ["--set", "controller.q"]),
]


def _set_mistake(pairs: list[str], needles: list[str]) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        res = unimoto(
            "run", "unicycle_circle", *sets("duration=0.1", *pairs), "--out", "out", cwd=tmp
        )
        line = one_line(res, 2, *needles)
        nothing_in(tmp / "out")
        # Named as the --set, not as a mistake of the shipped file.
        need(not line.split(": ", 2)[1].startswith("/"), f"blames the shipped file: {line[:300]!r}")

    return run


for _n, _p, _f in SET_MISTAKES:
    case("scenario", _n)(_set_mistake(_p, _f))


@case("scenario", "missing_file")
def _missing_file(tmp: Path) -> None:
    refused(unimoto("run", "nothere.yaml", "--out", "out", cwd=tmp), tmp / "out", "nothere.yaml")


@case("scenario", "a_folder_as_scenario")
def _folder_scenario(tmp: Path) -> None:
    (tmp / "adir.yaml").mkdir()
    refused(unimoto("run", "adir.yaml", "--out", "out", cwd=tmp), tmp / "out", "adir.yaml")


# --- API misuse: unimoto's ScenarioError naming the argument --------------------------

API_PROBE = """
import json, sys
import unimoto
from unimoto.models.errors import ScenarioError
try:
    {call}
except BaseException as exc:
    print(json.dumps({{"type": type(exc).__name__, "scenario_error": isinstance(exc, ScenarioError),
                      "msg": str(exc)}}))
else:
    print(json.dumps({{"type": None}}))
"""

# (name, statement, what the message must name)
API_CASES: list[tuple[str, str, str]] = [
    ("overrides_is_int", 'unimoto.run("unicycle_circle", overrides=5)', "overrides"),
    ("overrides_is_none", 'unimoto.run("unicycle_circle", overrides=None)', "overrides"),
    ("overrides_hold_int", 'unimoto.run("unicycle_circle", overrides=[5])', "overrides"),
    (
        "out_dir_is_int",
        'unimoto.run("unicycle_circle", out_dir=5, overrides=["duration=0.1"])',
        "out_dir",
    ),
    ("scenario_is_int", "unimoto.run(5)", "scenario"),
    (
        "scenario_fails_validation",
        's = unimoto.load_scenario("unicycle_circle"); '
        "s = s.model_copy(update={'duration': -1.0}); unimoto.run(s)",
        "duration",
    ),
    (
        "scenario_holds_a_dict",
        's = unimoto.load_scenario("unicycle_circle"); '
        "s = s.model_copy(update={'plant': {'kind': 'model', 'wheels': 3}}); "
        "unimoto.run(s, overrides=['duration=0.1'])",
        "plant",
    ),
    (
        "controller_is_int",
        'unimoto.run("unicycle_circle", controller=5, overrides=["duration=0.1"])',
        "controller",
    ),
    ("load_scenario_overrides_int", 'unimoto.load_scenario("unicycle_circle", 5)', "overrides"),
]


def _api(call: str, needle: str) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        res = py(API_PROBE.format(call=call), cwd=tmp)
        need(res.rc == 0 and res.out.strip(), f"the probe died; {res.seen()}")
        got = json.loads(res.out.strip().splitlines()[-1])
        need(got["type"] is not None, "nothing was raised")
        need(
            got["scenario_error"], f"raised {got['type']}: {got['msg'][:200]!r}, not ScenarioError"
        )
        need(needle in got["msg"], f"the message does not name {needle!r}: {got['msg'][:200]!r}")
        need("\n" not in got["msg"], f"a message of several lines: {got['msg'][:200]!r}")

    return run


for _n, _c, _needle in API_CASES:
    case("api", _n)(_api(_c, _needle))


@case("api", "unknown_keyword_is_a_type_error")
def _unknown_keyword(tmp: Path) -> None:
    """A keyword the call does not take is Python's TypeError naming it (a call's
    signature, not a scenario's content: the convention of every Python function)."""
    res = py(API_PROBE.format(call='unimoto.run("unicycle_circle", bogus=1)'), cwd=tmp)
    need(res.rc == 0 and res.out.strip(), f"the probe died; {res.seen()}")
    got = json.loads(res.out.strip().splitlines()[-1])
    need(got["type"] == "TypeError", f"raised {got['type']}: {got['msg'][:200]!r}")
    need("bogus" in got["msg"], f"the message does not name 'bogus': {got['msg'][:200]!r}")


@case("api", "overrides_one_string_is_applied")
def _one_string(tmp: Path) -> None:
    """docs: overrides is a list or tuple of strings, or one string."""
    res = py(
        'import unimoto; o = unimoto.run("unicycle_circle", overrides="duration=0.1"); '
        "print(o.status, round(float(o.t[-1]), 6))",
        cwd=tmp,
    )
    need(
        res.rc == 0 and res.out.split()[-2:] == ["ok", "0.1"], f"{res.out.strip()!r}; {res.seen()}"
    )


@case("api", "scenario_holding_a_valid_dict_is_validated_again")
def _valid_dict(tmp: Path) -> None:
    code = (
        'import unimoto; s = unimoto.load_scenario("unicycle_circle"); '
        "s = s.model_copy(update={'plant': {'kind': 'model'}}); "
        "o = unimoto.run(s, overrides=['duration=0.1']); print(o.status, o.metrics['plant'])"
    )
    res = py(code, cwd=tmp)
    need(
        res.rc == 0 and res.out.split()[-2:] == ["ok", "model"],
        f"{res.out.strip()!r}; {res.seen()}",
    )


# --- plugins --------------------------------------------------------------------------

FAULTS = '''\
import sys

import numpy as np

from unimoto.estimators.ekf import EKF


class Law:
    """The feedforward with a pull towards the reference."""

    def reset(self, u0):
        pass

    def __call__(self, t, belief, ref):
        e = np.asarray(ref.state(t))[:2] - np.asarray(belief.x)[:2]
        return np.asarray(ref.input(t)) + 0.5 * e


class Returns(Law):
    def __init__(self, what):
        self.what = what

    def __call__(self, t, belief, ref):
        u = super().__call__(t, belief, ref)
        if t < 0.05:
            return u
        return {
            "complex": lambda: u + 1j,
            "object": lambda: np.array([u[0], None], dtype=object),
            "shape": lambda: np.append(u, 0.0),
            "ragged": lambda: [u[0], [1.0, 2.0]],
            "string": lambda: ["1.0", "2.0"],
            "bool": lambda: np.array([True, False]),
        }[self.what]()


class Exits(Law):
    def __init__(self, code):
        self.code = code

    def __call__(self, t, belief, ref):
        if t >= 0.05:
            sys.exit(self.code)
        return super().__call__(t, belief, ref)


class Raises(Law):
    def __call__(self, t, belief, ref):
        if t >= 0.05:
            return [0.0][7]  # THE_RAISE
        return super().__call__(t, belief, ref)


class Scribbler(Law):
    """The same law, then it writes into everything it was handed."""

    def __call__(self, t, belief, ref):
        u = super().__call__(t, belief, ref)
        belief.x[:] = 1e3
        belief.P[:] = 7.0
        if belief.velocity is not None:
            belief.velocity[:] = 9.0
        return u


class ShortCall:
    def reset(self, u0):
        pass

    def __call__(self, t, belief):
        return np.zeros(2)


def make(ctx):
    law = ctx.params.get("law", "law")
    if law == "returns":
        return Returns(ctx.params["what"])
    if law == "exits":
        return Exits(ctx.params["code"])
    if law == "raises":
        return Raises()
    if law == "scribbler":
        return Scribbler()
    if law == "short_call":
        return ShortCall()
    if law == "a_class":
        return Law
    if law == "factory_raises":
        raise ValueError("this factory refuses")
    return Law()


class ResetX0:
    def reset(self, x0):
        pass

    def predict(self, u, dt):
        pass

    def update(self, z, idx):
        pass

    @property
    def belief(self):
        return None


class Spoiled:
    """The built-in EKF with P made wrong from the 6th prediction on."""

    def __init__(self, ctx, spoil):
        self.ekf = EKF(model=ctx.model, meas_std=ctx.sensors.state_noise_std, process_var=0.001)
        self.spoil = spoil
        self.k = 0

    def _b(self, b):
        if self.k <= 5:
            return b
        P = np.array(b.P)
        P = {
            "asymmetric": lambda: P + np.triu(np.ones_like(P), 1),
            "negative": lambda: -P - np.eye(len(P)),
            "shape": lambda: P[:2, :2],
            "nan": lambda: P * np.nan,
        }[self.spoil]()
        return type(b)(b.x, P, b.velocity)

    def reset(self, x0, P0):
        self.k = 0
        return self.ekf.reset(x0, P0)

    def predict(self, u, dt):
        self.k += 1
        return self._b(self.ekf.predict(u, dt))

    def update(self, z, idx):
        return self._b(self.ekf.update(z, idx))

    @property
    def belief(self):
        return self.ekf.belief


def make_estimator(ctx):
    if ctx.params.get("kind") == "reset_x0":
        return ResetX0()
    return Spoiled(ctx, ctx.params["spoil"])
'''

PLUGIN_SCN = """\
name: plug
vehicle: unicycle
duration: 0.2
seed: 0
plant: {{kind: model, timestep: 0.001}}
reference: {{path: circle, speed: 1.0}}
controller: {{kind: plugin, factory: "faults:make", rate_hz: 100, params: {params}}}
"""
ESTIMATOR_SCN = """\
name: plug
vehicle: unicycle
duration: 0.2
seed: 0
plant: {{kind: model, timestep: 0.001}}
reference: {{path: circle, speed: 1.0}}
controller: {{kind: hinf, rate_hz: 100}}
estimator: {{kind: plugin, factory: "faults:make_estimator", measure: [x, y],
             noise_std: [0.02, 0.02], initial_std: 0.5, params: {params}}}
"""


def plugin_env(tmp: Path) -> dict[str, str]:
    write(tmp, {"lib/faults.py": FAULTS, "lib/exits_at_import.py": "import sys\nsys.exit(7)\n"})
    rest = _ENV0.get("PYTHONPATH")
    return env_of({"PYTHONPATH": os.pathsep.join([str(tmp / "lib"), *([rest] if rest else [])])})


def run_plugin(tmp: Path, params: str, estimator: bool = False, *extra: str) -> Res:
    env = plugin_env(tmp)
    write(tmp, {"plug.yaml": (ESTIMATOR_SCN if estimator else PLUGIN_SCN).format(params=params)})
    return unimoto("run", "plug.yaml", "--out", "out", *extra, cwd=tmp, env=env)


def _plugin_error(
    params: str, needle: str, estimator: bool = False
) -> Callable[[Path], str | None]:
    """A runtime fault: exit 1, status plugin_error naming it, three whole files."""

    def run(tmp: Path) -> None:
        res = run_plugin(tmp, params, estimator)
        need(res.rc == 1, f"expected exit 1; {res.seen()}")
        m = whole_run(tmp / "out", "plug", "plugin_error")
        need(
            needle in m.get("message", ""), f"message does not say {needle!r}: {m.get('message')!r}"
        )
        status = [s for s in res.out.splitlines() if s.startswith("plug: status")]
        need(len(status) == 1, f"the status is not one line: {res.out[-300:]!r}")

    return run


PLUGIN_RUNTIME = [
    ("returns_complex", "{law: returns, what: complex}", "complex"),
    ("returns_object_array", "{law: returns, what: object}", "object"),
    ("returns_wrong_shape", "{law: returns, what: shape}", "shape (3,)"),
    ("returns_ragged", "{law: returns, what: ragged}", "controller plugin"),
    ("returns_strings", "{law: returns, what: string}", "controller plugin"),
    ("returns_booleans", "{law: returns, what: bool}", "controller plugin"),
    ("sys_exit_0_in_step", "{law: exits, code: 0}", "SystemExit: 0"),
    ("sys_exit_3_in_step", "{law: exits, code: 3}", "SystemExit: 3"),
]
for _n, _p, _needle in PLUGIN_RUNTIME:
    case("plugin", _n)(_plugin_error(_p, _needle))

PLUGIN_P = [
    ("estimator_P_asymmetric", "{spoil: asymmetric}", "not symmetric"),
    ("estimator_P_negative_definite", "{spoil: negative}", "positive semidefinite"),
    ("estimator_P_wrong_shape", "{spoil: shape}", "shape (2, 2)"),
    ("estimator_P_nan", "{spoil: nan}", "P"),
]
for _n, _p, _needle in PLUGIN_P:
    case("plugin", _n)(_plugin_error(_p, _needle, estimator=True))


def _plugin_refused(
    params: str, needle: str, estimator: bool = False
) -> Callable[[Path], str | None]:
    """Refused at build: exit 2, one line naming the file and the factory key, no files."""

    def run(tmp: Path) -> None:
        res = run_plugin(tmp, params, estimator)
        key = "estimator.factory" if estimator else "controller.factory"
        refused(res, tmp / "out", "plug", key, needle)

    return run


PLUGIN_BUILD = [
    ("controller_wrong_arity", "{law: short_call}", "__call__(t, belief)", False),
    ("estimator_reset_x0_only", "{kind: reset_x0}", "reset(x0)", True),
    ("factory_returns_a_class", "{law: a_class}", "class", False),
    ("factory_raises", "{law: factory_raises}", "this factory refuses", False),
]
for _n, _p, _needle, _e in PLUGIN_BUILD:
    case("plugin", _n)(_plugin_refused(_p, _needle, _e))


@case("plugin", "sys_exit_7_at_import")
def _exit_at_import(tmp: Path) -> None:
    env = plugin_env(tmp)
    write(
        tmp,
        {
            "plug.yaml": PLUGIN_SCN.format(params="{}").replace(
                "faults:make", "exits_at_import:make"
            )
        },
    )
    res = unimoto("run", "plug.yaml", "--out", "out", cwd=tmp, env=env)
    refused(res, tmp / "out", "controller.factory", "SystemExit: 7")


@case("plugin", "module_not_found")
def _no_module(tmp: Path) -> None:
    write(
        tmp, {"plug.yaml": PLUGIN_SCN.format(params="{}").replace("faults:make", "nosuchmod:make")}
    )
    refused(unimoto("run", "plug.yaml", "--out", "out", cwd=tmp), tmp / "out", "controller.factory")


@case("plugin", "factory_given_as_file_path")
def _file_path_factory(tmp: Path) -> None:
    """`path/to/file.py:Name` (docs/plugins.md names `module:attribute` only): a run or a
    one-line refusal, never a traceback."""
    plugin_env(tmp)
    write(
        tmp,
        {"plug.yaml": PLUGIN_SCN.format(params="{}").replace("faults:make", "lib/faults.py:make")},
    )
    res = unimoto("run", "plug.yaml", "--out", "out", cwd=tmp)
    no_traceback(res)
    if res.rc == 2:
        refused(res, tmp / "out", "controller.factory")
    else:
        need(res.rc == 0, f"expected exit 0 or 2; {res.seen()}")
        whole_run(tmp / "out", "plug", "ok")


@case("plugin", "raise_keeps_traceback_file_and_line")
def _raise_traceback(tmp: Path) -> None:
    res = run_plugin(tmp, "{law: raises}")
    need(res.rc == 1, f"expected exit 1; {res.seen()}")
    m = whole_run(tmp / "out", "plug", "plugin_error")
    line = next(i for i, t in enumerate(FAULTS.splitlines(), 1) if "THE_RAISE" in t)
    frames = (m.get("traceback") or {}).get("frames") or []
    need(frames, f"no traceback frames in the metrics: {str(m.get('traceback'))[:200]}")
    need(
        frames[-1].get("file", "").endswith("faults.py") and frames[-1].get("line") == line,
        f"innermost frame {frames[-1]}, expected faults.py line {line}",
    )
    need(f'faults.py", line {line}' in res.err, f"stderr lacks the frame; {res.seen()}")
    status = [s for s in res.out.splitlines() if s.startswith("plug: status")]
    need(len(status) == 1 and "IndexError" in status[0], f"status line: {status}")
    need("\n" not in m.get("message", "\n"), "the message is several lines")


@case("plugin", "system_exit_through_api_keeps_caller")
def _api_system_exit(tmp: Path) -> None:
    env = plugin_env(tmp)
    code = """
    import unimoto
    out = unimoto.run("unicycle_circle", overrides=["duration=0.2", "plant.kind=model",
        "controller.kind=plugin", "controller.factory=faults:make",
        'controller.params={law: exits, code: 0}'])
    print("STILL_HERE", out.status)
    """
    res = py(code, cwd=tmp, env=env)
    need(
        res.rc == 0 and "STILL_HERE plugin_error" in res.out,
        f"the caller's process ended; {res.seen()}",
    )


@case("plugin", "system_exit_object_through_api")
def _api_system_exit_obj(tmp: Path) -> None:
    code = """
    import sys, unimoto
    class Bye:
        def reset(self, u0): pass
        def __call__(self, t, belief, ref): sys.exit(5)
    sets = ["duration=0.1", "plant.kind=model"]
    out = unimoto.run("unicycle_circle", controller=Bye(), overrides=sets)
    print("STILL_HERE", out.status)
    """
    res = py(code, cwd=tmp)
    need(
        res.rc == 0 and "STILL_HERE plugin_error" in res.out,
        f"the caller's process ended; {res.seen()}",
    )


@case("plugin", "suite_with_exiting_plugin_not_green")
def _suite_plugin(tmp: Path) -> None:
    env = plugin_env(tmp)
    write(tmp, {"plug.yaml": PLUGIN_SCN.format(params="{law: law}")})
    first = unimoto(
        "suite", "plug.yaml", "--baseline", "b.json", "--update", "--out", "o1", cwd=tmp, env=env
    )
    need(
        first.rc == 0 and (tmp / "b.json").is_file(), f"could not make the baseline; {first.seen()}"
    )
    write(tmp, {"plug.yaml": PLUGIN_SCN.format(params="{law: exits, code: 0}")})
    res = unimoto(
        "suite", "plug.yaml", "--baseline", "b.json", "--jobs", "2", "--out", "o2", cwd=tmp, env=env
    )
    no_traceback(res)
    need(res.rc != 0, f"a false success; {res.seen()}")
    need("plugin_error" in res.out + res.err, f"nothing says plugin_error: {res.out[-300:]!r}")


@case("plugin", "suite_update_with_raising_plugin")
def _suite_update_plugin(tmp: Path) -> None:
    env = plugin_env(tmp)
    write(tmp, {"plug.yaml": PLUGIN_SCN.format(params="{law: raises}")})
    res = unimoto(
        "suite",
        "plug.yaml",
        "--baseline",
        "b.json",
        "--update",
        "--jobs",
        "2",
        "--out",
        "o",
        cwd=tmp,
        env=env,
    )
    need(res.rc in (0, 1), f"expected the suite to run (exit 0 or 1); {res.seen()}")
    need(res.rc != 0 or "plugin_error" in res.out, f"a false success; {res.seen()}")
    need("Traceback (most recent call last)" not in res.out, "a traceback in the suite's table")


@case("plugin", "sweep_with_exiting_plugin_not_green")
def _sweep_plugin(tmp: Path) -> None:
    env = plugin_env(tmp)
    write(tmp, {"plug.yaml": PLUGIN_SCN.format(params="{law: exits, code: 0}")})
    res = unimoto(
        "sweep",
        "plug.yaml",
        "--grid",
        "controller.params.code=0,3",
        "--jobs",
        "2",
        "--out",
        "o",
        cwd=tmp,
        env=env,
    )
    no_traceback(res)
    need(res.rc in (0, 1), f"expected the sweep to run (exit 0 or 1); {res.seen()}")
    need(
        res.rc != 0 or "plugin_error" in res.out,
        f"a false success (exit 0, no plugin_error): {res.out[-400:]!r}",
    )
    tables = list((tmp / "o").glob("sweep_*.json"))
    if res.rc == 0:
        need(
            tables and "plugin_error" in tables[0].read_text(),
            "the table does not say plugin_error",
        )


@case("plugin", "sweep_with_raising_plugin_not_green")
def _sweep_raise(tmp: Path) -> None:
    env = plugin_env(tmp)
    write(tmp, {"plug.yaml": PLUGIN_SCN.format(params="{law: raises}")})
    res = unimoto(
        "sweep",
        "plug.yaml",
        "--grid",
        "controller.params.what=a,b",
        "--jobs",
        "2",
        "--out",
        "o",
        cwd=tmp,
        env=env,
    )
    need(res.rc in (0, 1), f"expected the sweep to run (exit 0 or 1); {res.seen()}")
    need(res.rc == 1 or "plugin_error" in res.out, f"a false success: {res.out[-400:]!r}")
    return f"exit {res.rc}"


@case("plugin", "sweep_plugin_tracebacks_are_whole_lines")
def _sweep_lines(tmp: Path) -> None:
    """Two workers' plugin tracebacks on stderr: each ends its lines, none glued on."""
    env = plugin_env(tmp)
    write(tmp, {"plug.yaml": PLUGIN_SCN.format(params="{law: raises}")})
    res = unimoto(
        "sweep",
        "plug.yaml",
        "--grid",
        "controller.params.what=a,b,c,d",
        "--jobs",
        "2",
        "--out",
        "o",
        cwd=tmp,
        env=env,
    )
    glued = [s for s in res.err_lines() if "unimoto: " in s[1:]]
    need(not glued, f"lines run into each other: {glued[:2]}")


def _npz_and_metrics(out: Path, name: str) -> tuple[dict[str, Any], dict[str, Any]]:
    import numpy as np

    with np.load(out / f"{name}.npz") as a:
        arrays = {k: a[k].copy() for k in a.files}
    m = json.loads((out / f"{name}.json").read_text())
    return arrays, m


@case("plugin", "controller_writing_into_belief_changes_nothing")
def _scribbler(tmp: Path) -> None:
    import numpy as np

    env = plugin_env(tmp)
    scn = PLUGIN_SCN.replace(
        "plant: {{kind: model, timestep: 0.001}}", "plant: {{kind: mujoco, timestep: 0.001}}"
    )
    write(
        tmp,
        {
            "law.yaml": scn.format(params="{law: law}").replace("name: plug", "name: same"),
            "scr.yaml": scn.format(params="{law: scribbler}").replace("name: plug", "name: same"),
        },
    )
    a = unimoto("run", "law.yaml", "--out", "a", cwd=tmp, env=env)
    b = unimoto("run", "scr.yaml", "--out", "b", cwd=tmp, env=env)
    need(a.rc == 0 and b.rc == 0, f"runs failed: law {a.seen()}; scribbler {b.seen()}")
    (xa, ma), (xb, mb) = _npz_and_metrics(tmp / "a", "same"), _npz_and_metrics(tmp / "b", "same")
    diff = [
        k
        for k in xa
        if k not in xb
        or xa[k].shape != xb[k].shape
        or not np.array_equal(xa[k], xb[k], equal_nan=xa[k].dtype.kind in "fc")
    ]
    diff = [k for k in diff if "time" not in k and "wall" not in k]
    need(not diff, f"recorded arrays differ: {diff[:6]}")
    for key in ("rmse", "late_rmse", "max_abs_error", "control_effort"):
        need(ma.get(key) == mb.get(key), f"metrics {key} differ: {ma.get(key)} vs {mb.get(key)}")


# --- numeric extremes the schema accepts: a status or a refusal, never a traceback ------

EKF = "estimator={{kind: ekf, measure: [x, y], noise_std: [0.02, 0.02], {}}}"
UKF = "estimator={{kind: ukf, measure: [x, y], {}}}"
DKF = "estimator={{kind: dkf, measure: [x, y], {}}}"
NUMERIC: list[tuple[str, list[str]]] = [
    ("rho_1e-300", ["controller.rho=1e-300"]),
    ("r_1e-300", ["controller.r=1e-300"]),
    ("q_1e300", ["controller.q=[1e300, 1e300, 1e300]"]),
    ("reference_size_1e300", ["reference.size=1e300"]),
    ("reference_speed_1e300", ["reference.speed=1e300"]),
    ("initial_error_1e300", ["initial_error={x: 1e300, y: 0, theta: 0}"]),
    (
        "ekf_initial_std_1e30",
        ["estimator={kind: ekf, measure: [x, y], noise_std: [0.02, 0.02], initial_std: 1e30}"],
    ),
    (
        "sensor_rate_1e-300",
        [EKF.format("rate_hz: [1e-300, 1e-300]")],
    ),
    (
        "ukf_huge_noise",
        ["estimator={kind: ukf, measure: [x, y], noise_std: [1e300, 1e300], process_var: 1e300}"],
    ),
    (
        "dkf_process_var_1e300",
        ["estimator={kind: dkf, measure: [x, y], noise_std: [0.02, 0.02], process_var: 1e300}"],
    ),
    (
        "hinf_kf_theta_tiny_noise",
        ["estimator={kind: hinf, measure: [x, y], noise_std: [1e-300, 1e-300], theta: 0.0}"],
    ),
    ("input_noise_1e300", ["disturbance={input_noise_std: [1e300, 1e300]}"]),
    ("mujoco_mass_scale_1e-12", ["plant.kind=mujoco", "plant.mass_scale=1e-12"]),
    # The same at the bounds the schema accepts (harness/scenario.py): these must run.
    ("bound_rho_1e-3", ["controller.rho=0.001"]),
    ("bound_r_1e-6", ["controller.r=1e-6"]),
    ("bound_q_1e6", ["controller.q=[1e6, 1e6, 1e6]"]),
    ("bound_reference_size_1e4", ["reference.size=1e4"]),
    ("bound_reference_size_0.01", ["reference.size=0.01"]),
    ("bound_speed_40", ["reference.speed=40"]),
    ("bound_initial_error_1e3", ["initial_error={x: 1000, y: 0, theta: 0}"]),
    ("bound_ekf_initial_std_1e3", [EKF.format("initial_std: 1000")]),
    ("bound_ekf_rate_10hz_once", [EKF.format("rate_hz: [10, 10]")]),
    ("bound_ukf_noise_1e3", [UKF.format("noise_std: [1000, 1000], process_var: 1e6")]),
    ("bound_ukf_noise_1e-9", [UKF.format("noise_std: [1e-9, 1e-9], process_var: 1e-12")]),
    ("bound_dkf_process_var_1e6", [DKF.format("noise_std: [0.02, 0.02], process_var: 1e6")]),
    ("bound_input_noise_1e3", ["disturbance={input_noise_std: [1000, 1000]}"]),
    ("bound_mujoco_mass_scale_10", ["plant.kind=mujoco", "plant.mass_scale=10"]),
]


def _numeric(pairs: list[str]) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        write(tmp, {"n.yaml": SHORT})
        res = unimoto("run", "n.yaml", *sets(*pairs), "--out", "out", cwd=tmp)
        no_traceback(res)
        if res.rc == 2:
            refused(res, tmp / "out", "n.yaml")
            return f"refused: {res.err_lines()[0][:160]}"
        need(res.rc in (0, 1), f"expected exit 0, 1 or 2; {res.seen()}")
        m = whole_run(
            tmp / "out",
            "n",
            {"ok"} if res.rc == 0 else {"fell", "diverged", "infeasible", "plugin_error"},
        )
        if m["status"] != "ok":
            need(m.get("message"), "a failed status without a message")
        return f"ran: status {m['status']} {str(m.get('message'))[:120]}"

    return run


for _n, _p in NUMERIC:
    case("numeric", _n)(_numeric(_p))


# --- run files: refused with one line, exit 2 -----------------------------------------

_TEMPLATE_LOCK = threading.Lock()
_TEMPLATE: dict[str, Path] = {}


def two_runs(tmp: Path) -> Path:
    """Runs a (0.1 s) and b (0.2 s) in tmp/runs, copied from ones made once per script."""
    with _TEMPLATE_LOCK:
        if "runs" not in _TEMPLATE:
            src = Path(tempfile.mkdtemp(prefix="fault-set-runs-"))
            write(src, {"a.yaml": BASE.format(duration=0.1), "b.yaml": BASE.format(duration=0.2)})
            for n in ("a", "b"):
                r = unimoto("run", f"{n}.yaml", "--out", "runs", cwd=src)
                need(r.rc == 0, f"setup run {n} failed; {r.seen()}")
            _TEMPLATE["runs"] = src / "runs"
    shutil.copytree(_TEMPLATE["runs"], tmp / "runs")
    return tmp / "runs"


def _swap_npz(runs: Path) -> None:
    shutil.copy(runs / "b.npz", runs / "a.npz")


def _truncate_npz(runs: Path) -> None:
    data = (runs / "a.npz").read_bytes()
    (runs / "a.npz").write_bytes(data[: len(data) // 2])


def _unequal_npz(runs: Path) -> None:
    import numpy as np

    with np.load(runs / "a.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["t"] = arrays["t"][:-3]
    with open(runs / "a.npz", "wb") as f:
        np.savez(f, **arrays)


def _garbage_json(runs: Path) -> None:
    (runs / "a.json").write_text('{"scenario": "a"')


def _empty_json(runs: Path) -> None:
    (runs / "a.json").write_text("{}")


RUN_FILE_DAMAGE: dict[str, Callable[[Path], str | None]] = {
    "npz_of_another_run": _swap_npz,
    "truncated_npz": _truncate_npz,
    "arrays_of_unequal_length": _unequal_npz,
    "truncated_json": _garbage_json,
    "json_not_a_run": _empty_json,
}


def _run_file(command: str, damage: Callable[[Path], str | None]) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        runs = two_runs(tmp)
        damage(runs)
        before = sorted(p.name for p in runs.iterdir())
        if command == "plot":
            res = unimoto("plot", "runs/a.json", "--out", "png", cwd=tmp)
            nothing_in(tmp / "png")
        else:
            res = unimoto("compare", "runs/a.json", "runs/b.json", "--png", "png/c.png", cwd=tmp)
            nothing_in(tmp / "png")
        one_line(res, 2, "a.")
        need(sorted(p.name for p in runs.iterdir()) == before, "files were added beside the runs")

    return run


for _d, _fn in RUN_FILE_DAMAGE.items():
    case("runfiles", f"plot_{_d}")(_run_file("plot", _fn))
    case("runfiles", f"compare_{_d}")(_run_file("compare", _fn))


@case("runfiles", "compare_png_dir_reports_no_part")
def _compare_png_dir(tmp: Path) -> None:
    two_runs(tmp)
    (tmp / "pngdir").mkdir()
    res = unimoto("compare", "runs/a.json", "runs/b.json", "--png", "pngdir", cwd=tmp)
    no_traceback(res)
    need(res.rc == 0, f"expected exit 0; {res.seen()}")
    need(".part" not in res.out + res.err, f"reports a .part path: {(res.out + res.err)[-300:]!r}")
    need(
        (tmp / "pngdir" / "compare.png").is_file(),
        f"no pngdir/compare.png: {sorted(os.listdir(tmp / 'pngdir'))}",
    )
    no_part(tmp / "pngdir")


@case("runfiles", "inspect_truncated_rrd")
def _inspect_rrd(tmp: Path) -> None:
    runs = two_runs(tmp)
    data = (runs / "a.rrd").read_bytes()
    (runs / "a.rrd").write_bytes(data[: len(data) // 3])
    one_line(unimoto("inspect", "runs/a.rrd", cwd=tmp), 2, "a.rrd")


@case("runfiles", "plot_out_is_a_file")
def _plot_out_file(tmp: Path) -> None:
    two_runs(tmp)
    (tmp / "afile").write_text("x")
    one_line(unimoto("plot", "runs/a.json", "--out", "afile", cwd=tmp), 2, "afile")


# --- bad baselines: exit 2, one line naming the file and the field -----------------------


def baseline_template(tmp: Path) -> dict[str, Any]:
    """A valid baseline of s.yaml (made once with `suite --update`, then copied)."""
    with _TEMPLATE_LOCK:
        if "baseline" not in _TEMPLATE:
            src = Path(tempfile.mkdtemp(prefix="fault-set-baseline-"))
            write(src, {"s.yaml": SHORT})
            r = unimoto(
                "suite", "s.yaml", "--baseline", "b.json", "--update", "--out", "o", cwd=src
            )
            need(r.rc == 0, f"setup: suite --update failed; {r.seen()}")
            _TEMPLATE["baseline"] = src / "b.json"
    write(tmp, {"s.yaml": SHORT})
    return json.loads(_TEMPLATE["baseline"].read_text())  # type: ignore[no-any-return]


def _entry(b: dict[str, Any]) -> dict[str, Any]:
    return b["scenarios"]["s"]  # type: ignore[no-any-return]


BASELINE_DAMAGE: list[tuple[str, Callable[[dict[str, Any]], Any], str]] = [
    ("entry_is_a_string", lambda b: b["scenarios"].update(s="ok"), "s"),
    ("figure_is_a_string", lambda b: _entry(b)["rmse"].update(x="0.1"), "x"),
    ("figure_is_nan", lambda b: _entry(b)["rmse"].update(x=math.nan), "x"),
    ("figure_is_infinity", lambda b: _entry(b)["rmse"].update(x=math.inf), "x"),
    ("figure_is_minus_infinity", lambda b: _entry(b)["rmse"].update(y=-math.inf), "y"),
    ("rtol_is_a_string", lambda b: b["tolerance"].update(rtol="0.1"), "rtol"),
    ("rtol_is_nan", lambda b: b["tolerance"].update(rtol=math.nan), "rtol"),
    ("atol_is_infinity", lambda b: b["tolerance"].update(atol=math.inf), "atol"),
    ("rtol_negative", lambda b: b["tolerance"].update(rtol=-0.1), "rtol"),
    ("ceiling_is_a_string", lambda b: _entry(b).update(ceiling={"x": "1e-3"}), "ceiling"),
    ("ceiling_is_nan", lambda b: _entry(b).update(ceiling={"x": math.nan}), "ceiling"),
    ("entry_tolerance_is_a_string", lambda b: _entry(b).update(tolerance={"rtol": "big"}), "rtol"),
    ("unknown_key_in_entry", lambda b: _entry(b).update(bogus=1), "bogus"),
    ("figure_is_a_list", lambda b: _entry(b)["rmse"].update(x=[0.1]), "x"),
    ("rmse_is_a_number", lambda b: _entry(b).update(rmse=0.1), "rmse"),
]


def _bad_baseline(
    damage: Callable[[dict[str, Any]], Any], field: str
) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        b = baseline_template(tmp)
        damage(b)
        text = json.dumps(b, indent=2)  # NaN / Infinity as Python's json writes them
        (tmp / "bad.json").write_text(text)
        res = unimoto("suite", "s.yaml", "--baseline", "bad.json", "--out", "o", cwd=tmp)
        refused(res, tmp / "o", "bad.json", field)
        need((tmp / "bad.json").read_text() == text, "the baseline was changed")

    return run


for _n, _dmg, _f in BASELINE_DAMAGE:
    case("baseline", _n)(_bad_baseline(_dmg, _f))


def _baseline_text(text: str, update: bool = False) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        baseline_template(tmp)
        (tmp / "bad.json").write_text(text)
        args = ["--update"] if update else []
        res = unimoto("suite", "s.yaml", "--baseline", "bad.json", *args, "--out", "o", cwd=tmp)
        refused(res, tmp / "o", "bad.json")
        need((tmp / "bad.json").read_text() == text, "the baseline was changed")

    return run


case("baseline", "invalid_json")(_baseline_text('{"tolerance": {"rtol": 0.1'))
case("baseline", "missing_keys_empty_object")(_baseline_text("{}"))
case("baseline", "missing_status_in_entry")(
    _baseline_text('{"scenarios": {"s": {"rmse": {"x": 0.1}}}}')
)
case("baseline", "baseline_is_a_list")(_baseline_text("[1, 2]"))
case("baseline", "invalid_json_with_update_untouched")(
    _baseline_text('{"scenarios": ', update=True)
)


# --- disk full: one line, exit 1, bounded, nothing whole-looking ------------------------


class Tmpfs:
    """A tmpfs of `size` bytes at `where`, unmounted on exit (needs root)."""

    def __init__(self, where: Path, size: int) -> None:
        self.where, self.size = where, size

    def __enter__(self) -> Path:
        if os.geteuid() != 0 or not shutil.which("mount"):
            raise Skip("mounting a tmpfs needs root")
        self.where.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={self.size}", "tmpfs", str(self.where)],
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            raise Skip(f"cannot mount a tmpfs: {r.stderr.strip()}")
        return self.where

    def __exit__(self, *exc: object) -> None:
        subprocess.run(["umount", "-l", str(self.where)], capture_output=True)


def fill(disk: Path) -> None:
    """Fill the disk to the last byte."""
    with open(disk / "filler", "wb", buffering=0) as f:
        for chunk in (b"\0" * 65536, b"\0" * 512, b"\0"):
            try:
                while True:
                    f.write(chunk)
            except OSError:
                pass


def nothing_whole_looking(folder: Path, allowed: set[str] = frozenset({"filler"})) -> None:  # type: ignore[assignment]
    left = sorted(p.name for p in folder.rglob("*") if p.is_file() and p.name not in allowed)
    need(not left, f"left on the full disk: {left[:6]}")


@case("disk", "rrd_on_full_disk")
def _disk_rrd(tmp: Path) -> None:
    write(tmp, {"long.yaml": BASE.format(duration=40.0)})
    with Tmpfs(tmp / "disk", 1_500_000) as disk:
        res = unimoto("run", "long.yaml", "--out", str(disk), cwd=tmp)
        one_line(res, 1, "no space")
        nothing_whole_looking(disk)


@case("disk", "out_already_full")
def _disk_already_full(tmp: Path) -> None:
    write(tmp, {"s.yaml": SHORT})
    with Tmpfs(tmp / "disk", 1_000_000) as disk:
        fill(disk)
        res = unimoto("run", "s.yaml", "--out", str(disk / "out"), cwd=tmp)
        no_traceback(res)
        need(res.rc in (1, 2), f"expected exit 1 or 2; {res.seen()}")
        one_line(res, res.rc, "space")
        nothing_whole_looking(disk)


@case("disk", "suite_update_baseline_on_full_disk")
def _disk_suite_update(tmp: Path) -> None:
    baseline_template(tmp)
    text = _TEMPLATE["baseline"].read_text()
    with Tmpfs(tmp / "disk", 1_000_000) as disk:
        (disk / "b.json").write_text(text)
        fill(disk)
        res = unimoto(
            "suite", "s.yaml", "--baseline", str(disk / "b.json"), "--update", "--out", "o", cwd=tmp
        )
        one_line(res, 1, "b.json")
        need((disk / "b.json").read_text() == text, "the baseline changed")
        nothing_whole_looking(disk, {"filler", "b.json"})


@case("disk", "sweep_cells_fail_for_lack_of_space")
def _disk_sweep(tmp: Path) -> None:
    write(tmp, {"long.yaml": BASE.format(duration=40.0)})
    with Tmpfs(tmp / "disk", 1_500_000) as disk:
        res = unimoto(
            "sweep",
            "long.yaml",
            "--grid",
            "controller.rho=10,20",
            "--jobs",
            "2",
            "--out",
            str(disk / "o"),
            cwd=tmp,
        )
        no_traceback(res)
        need(res.rc == 1, f"expected exit 1; {res.seen()}")
        need(len(res.err_lines()) <= 3, f"more than a line per failure on stderr; {res.seen()}")
        left = [
            p.name
            for p in disk.rglob("*")
            if p.is_file() and p.suffix in (".json", ".rrd", ".npz", ".part")
        ]
        whole = [n for n in left if n.endswith(".json")]
        need(not [n for n in left if n.endswith(".part")], f".part files left: {left}")
        for n in whole:  # a cell json must come with whole arrays and recording
            stem = n[: -len(".json")]
            need(
                (disk / "o" / f"{stem}.rrd").exists() or n.startswith("sweep_"),
                f"{n} without its .rrd",
            )


@case("disk", "sweep_table_on_full_disk")
def _disk_sweep_table(tmp: Path) -> None:
    """Cells fit (0.1 s runs, ~0.5 MB each on a 1.5 MB disk), the table may not."""
    write(tmp, {"s.yaml": SHORT})
    with Tmpfs(tmp / "disk", 1_500_000) as disk:
        res = unimoto(
            "sweep",
            "s.yaml",
            "--grid",
            "controller.rho=10,20,30,40",
            "--jobs",
            "2",
            "--out",
            str(disk / "o"),
            cwd=tmp,
        )
        no_traceback(res)
        need(res.rc in (0, 1), f"expected exit 0 or 1; {res.seen()}")
        no_part(disk)
        if res.rc == 0:
            need(list((disk / "o").glob("sweep_*")), "exit 0 without a table")


# --- signals: exit 143, no orphan workers ----------------------------------------------


def descendants(pid: int) -> set[int]:
    parent: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z":
            parent[int(stat.parent.name)] = int(fields[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, pp in parent.items() if pp in frontier} - found
        found |= frontier
    return found


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_for(cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.1)
    return False


def _signal_batch(command: str, sig: int, rc: int) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        if command == "suite":
            write(
                tmp,
                {
                    "a_short.yaml": BASE.format(duration=0.5),
                    "b_long.yaml": LONG,
                    "c_long.yaml": LONG,
                    "d.yaml": LONG,
                },
            )
            args = [
                "suite",
                "a_short.yaml",
                "b_long.yaml",
                "c_long.yaml",
                "d.yaml",
                "--baseline",
                "b.json",
                "--update",
            ]
            short = tmp / "out" / "a_short.json"
        else:
            write(tmp, {"s.yaml": LONG})
            args = ["sweep", "s.yaml", "--grid", "duration=0.5,600,601,602"]
            short = tmp / "out" / "s__duration=0.5__seed=0.json"
        argv = [*UNIMOTO, *args, "--jobs", "2", "--out", "out", "--backend", "interpreted"]
        proc = subprocess.Popen(
            argv, cwd=tmp, env=env_of(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        try:
            ok = wait_for(
                lambda: (
                    proc.poll() is not None or (short.exists() and len(descendants(proc.pid)) >= 2)
                ),
                90,
            )
            need(ok and proc.poll() is None, f"the workers did not start (exit {proc.poll()})")
            time.sleep(1.0)
            family = descendants(proc.pid)
            proc.send_signal(sig)
            try:
                _, err = proc.communicate(timeout=60)
            except subprocess.TimeoutExpired as exc:
                raise Fail("hang: no exit within 60 s of the signal") from exc
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        res = Res(proc.returncode, "", err, 0.0)
        no_traceback(res)
        need(proc.returncode == rc, f"expected exit {rc}; {res.seen()}")
        time.sleep(3.0)
        orphans = sorted(p for p in family if alive(p))
        for p in orphans:  # do not leave them running
            try:
                os.kill(p, signal.SIGKILL)
            except OSError:
                pass
        need(not orphans, f"processes outlived it: {orphans}")
        no_part(tmp / "out")
        need(not (tmp / "b.json").exists(), "a baseline was written by an interrupted suite")
        need(not list((tmp / "out").glob("sweep_*")), "a table was written by an interrupted sweep")

    return run


case("signals", "sigterm_suite_jobs_2")(_signal_batch("suite", signal.SIGTERM, 143))
case("signals", "sigterm_sweep_jobs_2")(_signal_batch("sweep", signal.SIGTERM, 143))
case("signals", "sigint_sweep_jobs_2")(_signal_batch("sweep", signal.SIGINT, 130))


@case("signals", "sigterm_run")
def _sigterm_run(tmp: Path) -> None:
    write(tmp, {"l.yaml": LONG})
    proc = subprocess.Popen(
        [*UNIMOTO, "run", "l.yaml", "--out", "out", "--backend", "interpreted"],
        cwd=tmp,
        env=env_of(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        time.sleep(8.0)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    res = Res(proc.returncode, "", err, 0.0)
    no_traceback(res)
    need(proc.returncode == 143, f"expected exit 143; {res.seen()}")
    whole_run(tmp / "out", "l", "interrupted")


# --- limits ---------------------------------------------------------------------------


@case("limits", "suite_jobs_64_one_scenario")
def _jobs_64(tmp: Path) -> None:
    write(tmp, {"only.yaml": LONG})
    argv = [
        *UNIMOTO,
        "suite",
        "only.yaml",
        "--baseline",
        "b.json",
        "--update",
        "--jobs",
        "64",
        "--out",
        "out",
        "--backend",
        "interpreted",
    ]
    proc = subprocess.Popen(
        argv, cwd=tmp, env=env_of(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    most: set[int] = set()
    try:
        end = time.monotonic() + 12.0
        while time.monotonic() < end and proc.poll() is None:
            now = {p for p in descendants(proc.pid) if "resource_tracker" not in _cmdline(p)}
            most = now if len(now) > len(most) else most
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.communicate(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    need(len(most) <= 1, f"{len(most)} worker processes for one run")
    return f"at most {len(most)} worker process(es)"


def _cmdline(pid: int) -> str:
    try:
        return (
            Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        )
    except OSError:
        return ""


@case("limits", "sweep_10000_cells_announced_first")
def _sweep_10000(tmp: Path) -> None:
    write(tmp, {"s.yaml": LONG})
    rhos = ",".join(str(10 + i) for i in range(100))
    rs = ",".join(f"{0.1 + 0.001 * i:.3f}" for i in range(100))
    argv = [
        *UNIMOTO,
        "sweep",
        "s.yaml",
        "--grid",
        f"controller.rho={rhos}",
        "--grid",
        f"controller.r={rs}",
        "--jobs",
        "2",
        "--out",
        "out",
        "--backend",
        "interpreted",
    ]
    proc = subprocess.Popen(
        argv, cwd=tmp, env=env_of(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    lines: list[str] = []
    announced = threading.Event()
    files_then: list[str] = []

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line.rstrip())
            if re.search(r"10[,_ ]?000 runs", line) and not announced.is_set():
                if (tmp / "out").exists():
                    files_then.extend(p.name for p in (tmp / "out").glob("*.json"))
                announced.set()

    t = threading.Thread(target=read, daemon=True)
    t.start()
    try:
        got = announced.wait(100)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    need(got, f"no announcement of 10000 runs (exit {proc.returncode}): {lines[-3:]}")
    need(not files_then, f"runs finished before the announcement: {files_then[:3]}")


@case("limits", "sweep_without_grid_refused")
def _no_grid(tmp: Path) -> None:
    write(tmp, {"s.yaml": SHORT})
    refused(unimoto("sweep", "s.yaml", "--out", "o", cwd=tmp), tmp / "o", "s.yaml", "grid")


@case("limits", "sweep_shipped_scenario_without_grid_refused")
def _no_grid_shipped(tmp: Path) -> None:
    refused(unimoto("sweep", "unicycle_circle", "--out", "o", cwd=tmp), tmp / "o", "grid")


@case("limits", "sweep_empty_grid_axis_refused")
def _empty_axis(tmp: Path) -> None:
    write(tmp, {"s.yaml": SHORT + "grid: {controller.rho: []}\n"})
    refused(unimoto("sweep", "s.yaml", "--out", "o", cwd=tmp), tmp / "o", "s.yaml", "grid")


@case("limits", "jobs_0_refused")
def _jobs_0(tmp: Path) -> None:
    write(tmp, {"s.yaml": SHORT})
    refused(unimoto("suite", "s.yaml", "--jobs", "0", "--out", "o", cwd=tmp), tmp / "o", "--jobs")


@case("limits", "sweep_grid_unknown_key_refused")
def _grid_unknown(tmp: Path) -> None:
    write(tmp, {"s.yaml": SHORT})
    refused(
        unimoto("sweep", "s.yaml", "--grid", "controller.bogus=1,2", "--out", "o", cwd=tmp),
        tmp / "o",
        "controller.bogus",
    )


# --- the suite's output ---------------------------------------------------------------


@case("suite", "output_fits_on_a_screen")
def _suite_lines(tmp: Path) -> None:
    paths = [
        str(ROOT / "scenarios" / f)
        for f in (
            "unicycle_circle_onref_model.yaml",
            "unicycle_eight_onref_model.yaml",
            "unicycle_parking.yaml",
        )
    ]
    res = unimoto("suite", *paths, "--jobs", "2", "--out", "o", cwd=tmp, timeout=300)
    no_traceback(res)
    need(res.rc == 0, f"expected exit 0 against the shipped baseline; {res.seen()}")
    n = len(res.out.splitlines()) + len(res.err_lines())
    need(n <= 25, f"{n} lines of output for 3 scenarios")
    return f"{n} lines"


@case("suite", "regression_is_short_and_named")
def _suite_regression(tmp: Path) -> None:
    baseline_template(tmp)
    b = json.loads(_TEMPLATE["baseline"].read_text())
    b["scenarios"]["s"]["rmse"]["x"] *= 0.1  # the run is now 10x worse than its baseline
    (tmp / "b.json").write_text(json.dumps(b))
    res = unimoto("suite", "s.yaml", "--baseline", "b.json", "--out", "o", cwd=tmp)
    no_traceback(res)
    need(res.rc == 1, f"expected exit 1 for a regression; {res.seen()}")
    need(
        re.search(r"REGRESSION.*\bs\b.*x", res.out + res.err),
        f"no REGRESSION line naming s and x: {res.out[-300:]!r}",
    )
    need(len(res.out.splitlines()) <= 25, f"{len(res.out.splitlines())} lines for one scenario")


@case("suite", "mujoco_warnings_name_their_scenario")
def _suite_warnings(tmp: Path) -> None:
    warn = SHORT.replace(
        "kind: model, timestep: 0.001", "kind: mujoco, timestep: 0.001, mass_scale: 1e-12"
    )
    write(tmp, {"warnme.yaml": warn, "quiet.yaml": SHORT})
    res = unimoto(
        "suite",
        "warnme.yaml",
        "quiet.yaml",
        "--baseline",
        "b.json",
        "--update",
        "--jobs",
        "2",
        "--out",
        "o",
        cwd=tmp,
    )
    no_traceback(res)
    mj = [s for s in (res.out + "\n" + res.err).splitlines() if "MuJoCo" in s]
    need(mj, f"no MuJoCo warning shown at all; {res.seen()}")
    stray = [s for s in mj if "warnme" not in s]
    need(not stray, f"MuJoCo warnings not attributed to warnme: {stray[:2]}")
    need(not (tmp / "MUJOCO_LOG.TXT").exists(), "MUJOCO_LOG.TXT written into the working folder")
    return f"{len(mj)} MuJoCo lines, e.g. {mj[0][:80]!r}"


@case("suite", "run_mujoco_warnings_no_log_file")
def _run_warnings(tmp: Path) -> None:
    warn = SHORT.replace(
        "kind: model, timestep: 0.001", "kind: mujoco, timestep: 0.001, mass_scale: 1e-12"
    )
    write(tmp, {"warnme.yaml": warn})
    res = unimoto("run", "warnme.yaml", "--out", "o", cwd=tmp)
    no_traceback(res)
    need(res.rc == 1, f"expected exit 1 (diverged); {res.seen()}")
    need(not (tmp / "MUJOCO_LOG.TXT").exists(), "MUJOCO_LOG.TXT written into the working folder")
    whole_run(tmp / "o", "warnme", {"diverged", "fell"})


# --- the kernel cache -----------------------------------------------------------------


def cache_copy(tmp: Path, name: str = "cache") -> Path:
    """A copy of the warm compiled cache (an XDG_CACHE_HOME folder) under tmp."""
    if not _CACHE_VAR or not list(COMPILED_CACHE.rglob("*.nbi")):
        raise Skip(f"no compiled cache at {COMPILED_CACHE} (set UNIMOTO_COMPILED_CACHE)")
    dst = tmp / name
    shutil.copytree(COMPILED_CACHE, dst)
    return dst


def _damage_cache(cache: Path, which: str) -> None:
    files = list(cache.rglob("*.nbi" if which == "index" else "*.nbc"))
    need(files, f"no {which} file in the cache copy")
    for f in files:
        f.write_bytes(b"garbage\n" if which == "index" else f.read_bytes()[:64])


def _cache_fault(which: str, backend: str) -> Callable[[Path], str | None]:
    def run(tmp: Path) -> None:
        cache = cache_copy(tmp)
        _damage_cache(cache, which)
        env = env_of({"XDG_CACHE_HOME": str(cache)})
        res = unimoto(
            "run",
            "unicycle_circle",
            *sets("duration=0.1"),
            "--backend",
            backend,
            "--out",
            "o",
            cwd=tmp,
            env=env,
            timeout=600,
        )
        no_traceback(res)
        need(res.rc == 0, f"expected exit 0 (recovered); {res.seen()}")
        said = [s for s in res.err_lines() if "cache" in s and "unreadable" in s]
        need(len(said) <= 1, f"said more than once: {said}")
        whole_run(tmp / "o", "unicycle_circle", "ok")

    return run


case("cache", "corrupt_index_auto")(_cache_fault("index", "auto"))
case("cache", "truncated_data_auto")(_cache_fault("data", "auto"))
case("cache", "corrupt_index_compiled")(_cache_fault("index", "compiled"))
case("cache", "truncated_data_compiled")(_cache_fault("data", "compiled"))


NOBODY_PYTHON = os.environ.get("UNIMOTO_NOBODY_PYTHON", sys.executable)


def as_nobody(tmp: Path) -> tuple[list[str], Path]:
    """The command prefix to run as nobody, and an --out folder nobody owns.

    The interpreter is UNIMOTO_NOBODY_PYTHON (default this one): where this venv's base
    interpreter lives under /root, nobody cannot run it; point the variable at a python
    nobody can run whose site-packages is this venv's."""
    if os.geteuid() != 0 or not shutil.which("runuser"):
        raise Skip("running as nobody needs root and runuser")
    probe = subprocess.run(
        ["runuser", "-u", "nobody", "--", NOBODY_PYTHON, "-c", "import unimoto"],
        cwd="/",
        capture_output=True,
        text=True,
    )
    if probe.returncode != 0:
        raise Skip(
            f"nobody cannot run {NOBODY_PYTHON} with unimoto (set UNIMOTO_NOBODY_PYTHON): "
            f"{probe.stderr.strip()[-160:]}"
        )
    tmp.chmod(0o755)
    out = tmp / "out"
    out.mkdir()
    shutil.chown(out, "nobody")
    return ["runuser", "-u", "nobody", "--", "env"], out


def _readonly_warm(via_home: bool) -> Callable[[Path], str | None]:
    """A warm cache folder made read-only is still read: no compile line, fast."""

    def run(tmp: Path) -> None:
        prefix, out = as_nobody(tmp)
        home = tmp / "home"
        home.mkdir()
        if via_home:
            cache = cache_copy(home, ".cache")
            envs = [f"HOME={home}", "XDG_CACHE_HOME="]
        else:
            cache = cache_copy(tmp, "cache")
            envs = [f"HOME={home}", f"XDG_CACHE_HOME={cache}"]
        subprocess.run(["chmod", "-R", "a-w", str(cache), str(home)], check=True)
        base = env_of()
        base.pop("XDG_CACHE_HOME", None)
        res = unimoto(
            "run",
            "unicycle_circle",
            *sets("duration=0.1"),
            "--backend",
            "compiled",
            "--out",
            str(out),
            cwd=tmp,
            env=base,
            prefix=(*prefix, "CI=true", *envs),
            exe=[NOBODY_PYTHON, "-m", "unimoto"],
            timeout=600,
        )
        subprocess.run(["chmod", "-R", "u+w", str(tmp)], check=False)
        no_traceback(res)
        need(res.rc == 0, f"expected exit 0; {res.seen()}")
        need("compiling" not in res.err, f"it compiled again; {res.seen()}")
        need("cannot cache" not in res.err, f"cannot cache; {res.seen()}")
        need(res.wall < 30, f"took {res.wall:.1f} s (a warm start is about a second or two)")
        m = json.loads((out / "unicycle_circle.json").read_text())
        need(m.get("backend") == "compiled", f"backend {m.get('backend')!r}")

    return run


case("cache", "readonly_warm_cache_folder")(_readonly_warm(False))
case("cache", "readonly_home_with_warm_cache")(_readonly_warm(True))


def _readonly_cold(backend: str) -> Callable[[Path], str | None]:
    """Read-only HOME, nothing cached, read-only install (nobody cannot write the
    checkout): auto runs interpreted, compiled compiles for the process only; either says
    why in one line, and the run is whole."""

    def run(tmp: Path) -> None:
        prefix, out = as_nobody(tmp)
        home = tmp / "home"
        home.mkdir(mode=0o555)
        base = env_of()
        base.pop("XDG_CACHE_HOME", None)
        res = unimoto(
            "run",
            "unicycle_circle",
            *sets("duration=0.1"),
            "--backend",
            backend,
            "--out",
            str(out),
            cwd=tmp,
            env=base,
            prefix=(*prefix, "CI=true", f"HOME={home}", "XDG_CACHE_HOME="),
            exe=[NOBODY_PYTHON, "-m", "unimoto"],
            timeout=600,
        )
        no_traceback(res)
        need(res.rc == 0, f"expected exit 0; {res.seen()}")
        said = [s for s in res.err_lines() if "cannot be cached" in s]
        need(len(said) == 1, f"expected the reason once: {said}; {res.seen()}")
        m = whole_run(out, "unicycle_circle", "ok")
        want = "interpreted" if backend == "auto" else "compiled"
        need(m.get("backend") == want, f"backend {m.get('backend')!r}, expected {want}")

    return run


case("cache", "readonly_home_cold_auto")(_readonly_cold("auto"))
case("cache", "readonly_home_cold_compiled")(_readonly_cold("compiled"))


@case("cache", "readonly_home_cold_kernel_compile")
def _readonly_cold_compile(tmp: Path) -> None:
    """Read-only HOME, cold, read-only install: compiling a small package kernel (the
    unicycle model's f) must not crash with "cannot cache function"."""
    prefix, _ = as_nobody(tmp)
    home = tmp / "home"
    home.mkdir(mode=0o555)
    code = textwrap.dedent("""
        import numpy as np
        from unimoto.models.kernel import entry
        from unimoto.models import unicycle
        e = entry(unicycle.f)
        print("RESULT", e.run("compiled")(np.zeros(3), np.array([1.0, 0.0]))[0])
    """)
    base = env_of()
    base.pop("XDG_CACHE_HOME", None)
    res = sh(
        [*prefix, "CI=true", f"HOME={home}", "XDG_CACHE_HOME=", NOBODY_PYTHON, "-c", code],
        cwd=tmp,
        env=base,
        timeout=300,
    )
    no_traceback(res)
    need(res.rc == 0 and "RESULT 1.0" in res.out, f"expected RESULT 1.0; {res.seen()}")
    need("cannot cache" not in res.err, f"cannot cache; {res.seen()}")


# --- the runner -----------------------------------------------------------------------


@dataclass
class Outcome:
    case: Case
    verdict: str  # PASS, FAIL, SKIP
    detail: str
    wall: float


def run_case(c: Case) -> Outcome:
    tmp = Path(tempfile.mkdtemp(prefix=f"fault-{c.name[:40]}-"))
    t0 = time.monotonic()
    try:
        verdict, detail = "PASS", c.fn(tmp) or ""
    except Fail as exc:
        verdict, detail = "FAIL", str(exc)
    except Skip as exc:
        verdict, detail = "SKIP", str(exc)
    except Exception as exc:  # noqa: BLE001  (a broken case is a FAIL, said as such)
        verdict, detail = "FAIL", f"the case itself raised {type(exc).__name__}: {exc}"
    finally:
        subprocess.run(["chmod", "-R", "u+w", str(tmp)], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)
    return Outcome(c, verdict, detail.replace("\n", " | "), time.monotonic() - t0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--jobs", type=int, default=2, help="cases run in parallel (default 2)")
    ap.add_argument(
        "-k", dest="pick", default="", help="run only the cases whose class/name has this"
    )
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    args = ap.parse_args(argv)
    picked = [c for c in CASES if args.pick in f"{c.cls}/{c.name}"]
    if args.list:
        for c in picked:
            print(f"{c.cls:10} {c.name}")
        print(f"{len(picked)} cases")
        return 0
    t0 = time.monotonic()
    results: list[Outcome] = []
    lock = threading.Lock()

    def one(c: Case) -> Outcome:
        o = run_case(c)
        with lock:
            tail = f": {o.detail}" if o.detail else ""
            print(f"{o.verdict} {c.cls:9} {c.name} ({o.wall:.1f} s){tail}", flush=True)
        return o

    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(pool.map(one, picked))
    for made in _TEMPLATE.values():  # the runs and baseline made once for several cases
        shutil.rmtree(made.parent, ignore_errors=True)
    print()
    classes = sorted({o.case.cls for o in results})
    for cls in classes:
        mine = [o for o in results if o.case.cls == cls]
        counts = {v: sum(o.verdict == v for o in mine) for v in ("PASS", "FAIL", "SKIP")}
        p, f, k = counts["PASS"], counts["FAIL"], counts["SKIP"]
        print(f"{cls:10} {p:3d} / {len(mine):3d} passed, {f} failed, {k} skipped")
    fails = sum(o.verdict == "FAIL" for o in results)
    skips = sum(o.verdict == "SKIP" for o in results)
    passed = len(results) - fails - skips
    print(
        f"{'all':10} {passed:3d} / {len(results):3d} passed, {fails} failed, {skips} skipped "
        f"in {time.monotonic() - t0:.0f} s"
    )
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
