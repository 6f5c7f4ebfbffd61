"""Property test of the bad-input contract: generated scenario documents, `--set` overrides
and command lines go into `unimoto.harness.cli.main` (in this process, as the console
script calls it), and every outcome is either a valid run or exit 2 with one line on
stderr, no traceback and no output files.

Seeded (derandomize: the same examples on every machine), EXAMPLES examples. Documents
that validate run for at most 0.05 simulated seconds, mostly on the model plant.
UNIMOTO_FUZZ_EXAMPLES=N sets the number of examples, and UNIMOTO_FUZZ_RANDOM=1 draws
them at random (hypothesis's own seed, printed on a failure) instead of derandomizing:
`UNIMOTO_FUZZ_EXAMPLES=5000 UNIMOTO_FUZZ_RANDOM=1 pytest tests/test_fuzz.py`.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import signal
import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from unimoto.harness.cli import main
from unimoto.harness.output.arrays import load_arrays

EXAMPLES = int(os.environ.get("UNIMOTO_FUZZ_EXAMPLES", "300"))
RANDOM = os.environ.get("UNIMOTO_FUZZ_RANDOM", "") == "1"

TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=16)
FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -1.0, 1e-9, 1e308, 0.001, 0.5, 2.0, 10.0]),
)
SCALARS = st.one_of(st.none(), st.booleans(), st.integers(-(10**30), 10**30), FLOATS, TEXT)
JUNK = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(TEXT, inner, max_size=4),
    max_leaves=10,
)


def documents(noisy: bool) -> st.SearchStrategy[dict[str, Any]]:
    """Scenario trees over the schema's keys. Each key is present or not; its value is
    mostly a good one, sometimes a bad one a user could write (rate_hz 300 at 1 ms, a name
    '../x', speed 0); noisy: a value may also be anything at all, and junk keys appear."""

    def pick(good: list[Any], bad: list[Any]) -> st.SearchStrategy[Any]:
        plausible = st.sampled_from(good * 3 + bad)
        return st.one_of(plausible, plausible, JUNK) if noisy else plausible

    def tree(keys: dict[str, st.SearchStrategy[Any]]) -> st.SearchStrategy[Any]:
        return st.fixed_dictionaries({}, optional=keys)

    plant = st.fixed_dictionaries(
        {"kind": st.sampled_from(["model", "model", "model", "model", "mujoco"])},
        optional={
            "timestep": pick([0.001, 0.002, 0.005], [0.003, 1e-9, 0.0]),
            "mass_scale": pick([1.0], [1.3, 0.0]),
            "trail": pick([0.0], [0.05, 1.0]),
            "payload_kg": pick([0.0], [20.0, -1.0]),
        },
    )
    reference = tree(
        {
            "path": pick(["circle", "eight", "curve"], ["parking", "waypoints", "lane_change"]),
            "speed": pick([1.0, 2.0], [0.0, 50.0]),
            "size": pick([None, 2.0], [-1.0]),
            **({"waypoints": st.lists(st.tuples(FLOATS, FLOATS).map(list))} if noisy else {}),
        }
    )
    controller = tree(
        {
            "kind": pick(["hinf", "lqr", "none"], ["flatness", "mpc"]),
            "rate_hz": pick([100, 50, 200, 250], [300, 150, 0.1, 1e4]),
            "r": pick([0.1, 1.0], [0.0]),
            "rho": pick([10.0, 20.0], [0.01]),
            "on_infeasible": pick(["error", "hold", "raise_rho"], ["never"]),
            **({"q": st.lists(FLOATS, max_size=7)} if noisy else {}),
            **({"model_terms": st.lists(st.sampled_from(["crown", "x"]))} if noisy else {}),
        }
    )
    estimator = tree(
        {
            "kind": pick(["none", "ekf", "ukf"], ["dkf", "hinf", "kalman"]),
            "measure": pick([["x", "y"]], [["x"], ["psi", "y"], ["x", "x"]]),
            "theta": pick([0.0], [1000.0, 0.01, -1.0]),
            "initial_std": pick([0.5], [0.0]),
        }
    )
    state = st.sampled_from(["x", "y"] * 3 + ["psi", "z"]) | (TEXT if noisy else st.nothing())
    document = st.fixed_dictionaries(
        {"duration": pick([0.01, 0.02, 0.05], [0.015, -1.0, 1e9])},
        optional={
            "plant": plant,
            "name": st.one_of(pick(["run_a", "a.b", "Run-2"], ["../x", ".", "a/b", "x" * 250]))
            | (TEXT if noisy else st.nothing()),
            "vehicle": pick(["unicycle", "unicycle", "motorcycle"], ["bicycle"]),
            "seed": pick([0, 1, 2], [-1, 2.5]),
            "reference": reference,
            "initial_error": st.dictionaries(state, pick([0.1, -0.2], [float("inf")]), max_size=2),
            "controller": controller,
            "estimator": estimator,
            "disturbance": tree({"input_noise_std": pick([[0.01, 0.01]], [[0.1], [-1.0, 0.0]])}),
            **({"colour": JUNK} if noisy else {}),
        },
    )
    return document


def _dump(doc: dict[str, Any]) -> str:
    return yaml.safe_dump(doc, allow_unicode=True, sort_keys=False)


# A file's text: a generated document (clean or noisy), one with a line repeated or a
# junk line added, arbitrary text, or arbitrary bytes.
CLEAN, NOISY = documents(noisy=False).map(_dump), documents(noisy=True).map(_dump)
FILE = st.one_of(
    CLEAN,
    CLEAN,
    CLEAN,
    CLEAN,
    NOISY,
    NOISY,
    st.tuples(CLEAN, st.sampled_from(["duration: 0.02\n", "plant: {}\n", "- x\n"])).map("".join),
    st.tuples(NOISY, TEXT).map(lambda p: p[0] + p[1]),
    TEXT,
    st.binary(max_size=40),
)
KEYS = st.sampled_from(
    ["duration", "name", "seed", "vehicle", "plant.timestep", "plant.kind", "controller.rate_hz"]
    + ["controller.rho", "controller", "estimator.kind", "initial_error.x", "reference.path"]
    + ["a.b.c", "", "duration.x", "."]
)
VALUE = st.one_of(JUNK.map(lambda v: yaml.safe_dump(v, default_flow_style=True).strip()), TEXT)
OVERRIDE = st.one_of(st.tuples(KEYS, VALUE).map(lambda kv: f"{kv[0]}={kv[1]}"), TEXT)
COMMAND = st.one_of(
    st.tuples(st.just("run"), st.lists(OVERRIDE, max_size=3)),
    st.tuples(st.just("run"), st.lists(OVERRIDE, max_size=3)),
    st.tuples(
        st.just("sweep"),
        st.tuples(
            st.sampled_from(["controller.rho", "seed", "plant.timestep", "nope", "controller.r"]),
            st.lists(
                st.one_of(st.sampled_from(["5", "10", "0.002"]), VALUE), min_size=1, max_size=3
            ),
            st.sampled_from(["1", "0", "-1", "x", "2"]),
            st.sampled_from(["1", "0", "x"]),  # --jobs; 2 would fork a pool here
        ),
    ),
    st.tuples(st.just("junk"), st.lists(TEXT, max_size=4)),
)


def _argv(command: tuple[str, Any], scenario: Path, out: Path) -> list[str]:
    kind, extra = command
    if kind == "run":
        argv = ["run", str(scenario), "--out", str(out)]
        for o in extra:
            argv += ["--set", o]
        return argv
    if kind == "sweep":
        key, values, seeds, jobs = extra
        grid = f"{key}={','.join(values)}"
        return ["sweep", str(scenario), "--grid", grid, "--seeds", seeds, "--jobs", jobs]
    return [*extra, "--out", str(out)] if extra else ["--out", str(out)]


def _outcome(argv: list[str], out: Path) -> tuple[int, str]:
    """(exit code, stderr) of `unimoto ARGV` in this process, signal handlers restored."""
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    err, sink = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(sink):
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse's usage errors
                rc = exc.code if isinstance(exc.code, int) else 2
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
    return rc, err.getvalue()


def _check_run(out: Path, rc: int) -> None:
    """A run that ran left its three files, whole, and exit 0 means status ok."""
    files = sorted(out.iterdir())
    stems = {p.name.rsplit(".", 1)[0] for p in files}
    assert len(stems) == 1 and [p.suffix for p in files] == [".json", ".npz", ".rrd"], files
    m = json.loads(files[0].read_text())
    assert (m["status"] == "ok") == (rc == 0), m["status"]
    assert len(load_arrays(files[1]).t) >= 1
    assert files[2].stat().st_size > 0


def test_generated_input_is_a_valid_run_or_one_line_exit_2() -> None:
    seen: Counter[str] = Counter()

    @settings(
        max_examples=EXAMPLES,
        derandomize=not RANDOM,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(text=FILE, command=COMMAND)
    def one(text: str | bytes, command: tuple[str, Any]) -> None:
        root = Path(tempfile.mkdtemp(prefix="unimoto-fuzz-"))
        try:
            scenario = root / "fuzz.yaml"
            if isinstance(text, bytes):
                scenario.write_bytes(text)
            else:
                scenario.write_text(text, encoding="utf-8")
            out = root / "out"
            if command[0] == "sweep":
                out = root / "sweep"
            argv = _argv(command, scenario, out)
            if command[0] == "sweep":
                argv += ["--out", str(out)]
            rc, err = _outcome(argv, out)
            assert "Traceback" not in err, err
            if rc == 2:
                lines = err.strip().splitlines()
                assert len(lines) == 1 and lines[0].startswith("unimoto"), err
                assert not out.exists() or not any(out.iterdir()), sorted(out.iterdir())
                seen["refused"] += 1
            elif command[0] == "run":
                assert rc in (0, 1), (rc, err)
                _check_run(out, rc)
                seen["ran"] += 1
            elif command[0] == "junk":  # only a request for help exits otherwise
                assert rc == 0 and {"-h", "--help"} & set(argv), (rc, err)
                seen["help"] += 1
            else:
                assert rc == 0, (rc, err)
                assert (out / "sweep_fuzz.json").is_file()
                seen["swept"] += 1
        finally:
            shutil.rmtree(root, ignore_errors=True)

    one()
    assert sum(seen.values()) >= EXAMPLES
    # Not a degenerate sample: some documents ran, most were refused (the per-kind schema
    # and its bounds refuse more of them: 8 of 300 ran at the default seed).
    assert seen["ran"] >= 5 and seen["refused"] >= EXAMPLES // 2, seen
