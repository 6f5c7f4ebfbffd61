"""The `unimoto` command line: run, list, suite, sweep, compare, inspect, plot, bench.

Exit codes: 0 status ok; 1 the run ran but its status is not ok (or the suite
found a regression); 2 bad input (one line on stderr naming the file and the
field, no traceback, no output files); 128 + signal when interrupted.
"""

from __future__ import annotations

import argparse
import atexit
import os
import sys
import threading
from pathlib import Path
from typing import Any, NoReturn

# The loop works on 3x3 to 14x14 matrices: BLAS threads only add overhead there, and
# they fight the sweep's worker processes for the cores. Set before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
# The harness never renders with MuJoCo (Rerun shows the runs): without this, importing
# mujoco loads its GLFW window backend (about 70 ms of every command). Set MUJOCO_GL to a
# backend (egl, osmesa, glfw) before running the command to have one, for a plugin.
os.environ.setdefault("MUJOCO_GL", "disable")

from unimoto.models.errors import ScenarioError, UnimotoError  # noqa: E402


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage error as one line on stderr (exit 2) like every bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _jobs(text: str) -> int:
    """--jobs N: a whole number, at least 1."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{n}: must be at least 1")
    return n


def _out_dir(args: argparse.Namespace) -> Path:
    """The --out folder of a command, checked before any work (ScenarioError: exit 2)."""
    from unimoto.harness.output.atomic import check_out_dir

    out = Path(args.out)
    check_out_dir(out)
    return out


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3e}"
    return str(v)


def print_run_table(m: dict[str, Any]) -> None:
    names = list(m["rmse"])
    print(f"{m['scenario']}: status {m['status']}" + (f" ({m['message']})" if m["message"] else ""))
    width = max(len(n) for n in names + ["state"]) + 2
    cols = ["rmse", "late_rmse", "max_abs_error"]
    if "estimation_rmse" in m:
        cols.append("estimation_rmse")
    print("state".ljust(width) + "".join(c.rjust(17) for c in cols))
    for n in names:
        print(n.ljust(width) + "".join(_fmt(m[c].get(n)).rjust(17) for c in cols))
    ric = m.get("riccati", {})
    if ric.get("solves"):
        print(
            f"riccati: {ric['solves']} solves, {ric['infeasible']} infeasible, "
            f"median {_fmt(ric['median_us'])} us, rho used max {_fmt(ric['rho_used_max'])}"
        )
    for w in m.get("warnings", []):
        print(f"warning: {w}")
    print(f"sim {m['sim_time_s']:.2f} s in {m['wall_time_s']:.2f} s wall -> {m['recording']}")


def _quiet() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes") or not sys.stderr.isatty()


def cmd_run(args: argparse.Namespace) -> int:
    from unimoto.harness import run as run_mod
    from unimoto.harness.scenario import load_named

    scn = load_named(args.scenario, args.set)
    out_dir = _out_dir(args)
    stop = run_mod.install_signal_handlers()
    out = run_mod.run(
        scenario=scn,
        out_dir=out_dir,
        stop=stop,
        progress=not _quiet(),
        source=args.scenario,
        backend=args.backend,
        fill_cache=True,
    )
    print_run_table(out.metrics)
    return run_mod.exit_code(out.metrics["status"], stop)


def cmd_suite(args: argparse.Namespace) -> int:
    from unimoto.harness import shipped
    from unimoto.harness.batch.suite import run_suite

    return run_suite(
        paths=[Path(p) for p in args.paths] or [shipped.scenarios_dir()],
        baseline=Path(args.baseline) if args.baseline else shipped.baseline_path(),
        update=args.update,
        jobs=args.jobs,
        out_dir=_out_dir(args),
        progress=not _quiet(),
        verbose=args.verbose,
        backend=args.backend,
    )


def cmd_sweep(args: argparse.Namespace) -> int:
    from unimoto.harness import shipped
    from unimoto.harness.batch.sweep import run_sweep
    from unimoto.harness.scenario import resolve

    path = Path(args.scenario)
    sweep_named = None if path.exists() else shipped.sweep_path(args.scenario)
    return run_sweep(
        scenario=sweep_named or resolve(args.scenario),
        grids=args.grid,
        overrides=args.set,
        seeds=args.seeds,
        jobs=args.jobs,
        pool=args.pool,
        backend=args.backend,
        address=args.address,
        out_dir=_out_dir(args),
        progress=not _quiet(),
    )


def cmd_margin(args: argparse.Namespace) -> int:
    import json

    from unimoto.harness.batch import margin
    from unimoto.harness.batch.workers import stop_on_signals
    from unimoto.harness.scenario import load_named

    scn = load_named(args.scenario, list(args.set))  # bad input: exit 2 before any run
    ceilings = {}
    for text in args.late_rmse:
        name, _, value = text.partition("=")
        if name not in scn.state_names or not value:
            raise ScenarioError(f"--late-rmse {text!r}: expected STATE=MAX, STATE one of "
                                f"{', '.join(scn.state_names)}")  # fmt: skip
        try:
            ceilings[name] = float(value)
        except ValueError:
            raise ScenarioError(f"--late-rmse {text!r}: {value!r} is not a number") from None
    lo, hi = args.range
    for v in (lo, hi):  # the key takes both ends of the range (exit 2 before any run)
        load_named(args.scenario, [*args.set, f"{args.vary}={v!r}"])
    out = _out_dir(args)
    with stop_on_signals() as stop:
        m = margin.find_margin(
            args.scenario, args.vary, lo, hi,
            seeds=[scn.seed + i for i in range(args.seeds)], tol=args.tol, ceilings=ceilings,
            overrides=args.set, jobs=args.jobs, backend=args.backend, stop=stop,
            pool=args.pool, address=args.address, step=args.step, smallest=args.smallest,
        )  # fmt: skip
    text = margin.table(m)
    print(text)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"margin_{scn.name or Path(args.scenario).stem}_{args.vary.replace('.', '_')}"
    (out / f"{stem}.txt").write_text(text + "\n")
    (out / f"{stem}.json").write_text(json.dumps(margin.as_json(m), indent=2) + "\n")
    print(f"-> {out / stem}.txt, .json")
    return 0 if stop.signum is None else 128 + stop.signum


def cmd_list(args: argparse.Namespace) -> int:
    from unimoto.harness import shipped
    from unimoto.harness.batch.grid import cells_of, describe
    from unimoto.harness.batch.sweep_file import read_sweep_file
    from unimoto.harness.scenario import load

    names = shipped.scenario_names()
    sweeps = shipped.sweep_names()
    width = max(len(n) for n in names + sweeps) + 2
    print("scenarios (unimoto run NAME):")
    for name in names:
        scn = load(shipped.scenario_path(name))  # type: ignore[arg-type]
        est = scn.estimator.kind if scn.estimator.kind != "none" else "true state"
        print(
            f"  {name.ljust(width)}{scn.vehicle} on {scn.plant.kind}, {scn.reference.path}, "
            f"{scn.controller.kind} on {est}, {scn.duration:g} s"
        )
    print("sweeps (unimoto sweep NAME; --grid KEY=V1,V2,... adds or replaces an axis):")
    for name in sweeps:
        sw = read_sweep_file(shipped.sweep_path(name))  # type: ignore[arg-type]
        seeds = sw.seeds or 1
        runs = len(cells_of(sw.axes)) * seeds
        print(
            f"  {name.ljust(width)}{describe(sw.axes) or 'no grid'}; "
            f"{seeds} seed{'s' * (seeds != 1)}: {runs} runs"
        )
    return 0


def cmd_inspect(args: argparse.Namespace) -> int:
    from unimoto.harness.output.describe import describe

    print(describe(Path(args.path)))
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from unimoto.harness.output.atomic import check_out_dir
    from unimoto.harness.output.describe import read_metrics
    from unimoto.harness.output.plot import plot_run
    from unimoto.harness.output.run_files import read_arrays, read_run

    path = Path(args.path)
    if path.suffix == ".json":
        meta = read_metrics(path)
        _, arrays = read_run(path, meta)  # whole, and this run's (run_files.py)
        title = f"{meta['scenario']} ({meta['status']})"
    elif path.suffix == ".npz":
        arrays, title = read_arrays(path), path.stem
    else:
        raise ScenarioError(f"{path}: expected a RUN.json (or its RUN.npz)")
    out_dir = Path(args.out) if args.out else path.parent
    check_out_dir(out_dir)
    files = plot_run(arrays, out_dir=out_dir, stem=path.stem, title=title)
    for f in files:
        print(f)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from unimoto.harness.bench.report import main as bench_main

    out = Path(args.out) if args.out else None
    if out is not None:  # checked before minutes of measuring, not after them
        from unimoto.harness.output.atomic import check_out_dir

        if out.is_dir():
            raise ScenarioError(f"--out {out}: is a folder (give the path of the JSON file)")
        check_out_dir(out.parent)
    from unimoto.harness.bench.report import PARTS

    parts = tuple(PARTS) if args.only is None else tuple(p for p in args.only.split(",") if p)
    bad = [p for p in parts if p not in PARTS]
    if bad:
        raise ScenarioError(
            f"--only {args.only}: unknown part {bad[0]!r} (one of {', '.join(PARTS)})"
        )
    return bench_main(out=out, quick=args.quick, riccati_only=args.riccati, parts=parts)


def cmd_compare(args: argparse.Namespace) -> int:
    from unimoto.harness.output.compare import DEFAULT_METRICS, compare, figure_path

    paths = [Path(p) for p in args.runs]
    png = None if args.no_png else figure_path(args.png, paths[0].parent)
    labels = args.labels.split(",") if args.labels else None
    metrics = args.metrics.split(",") if args.metrics else DEFAULT_METRICS
    print(compare(paths, png=png, labels=labels, metrics=metrics, markdown=args.markdown))
    if png is not None:
        print(png)
    return 0


_SET_HELP = "override a dotted scenario key with a YAML value, e.g. controller.rho=20"
_BACKEND_HELP = (
    "how the kernels run: compiled, interpreted (the same code and figures, no compile), or "
    "auto (default: compiled when the disk cache has this run's step, else interpreted "
    "while a background process compiles it)"
)


def _backend_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--backend", choices=("auto", "compiled", "interpreted"), default="auto", help=_BACKEND_HELP
    )


def make_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="unimoto", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run one scenario headless")
    r.add_argument(
        "scenario", help="a scenario YAML file, or a shipped scenario's name (`unimoto list`)"
    )
    r.add_argument("--out", default="runs", help="output directory (default runs/)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=_SET_HELP)
    _backend_option(r)
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("suite", help="run scenarios and compare RMSE with the baseline")
    s.add_argument(
        "paths", nargs="*", help="scenario files or folders (default: the shipped scenarios)"
    )
    s.add_argument(
        "--baseline", default=None, help="baseline JSON file (default: the shipped baseline)"
    )
    s.add_argument("--update", action="store_true", help="rewrite the baseline from these runs")
    s.add_argument("--jobs", type=_jobs, default=1, help="parallel worker processes (default 1)")
    s.add_argument("--out", default="runs/suite", help="output directory (default runs/suite/)")
    _backend_option(s)
    s.add_argument(
        "--verbose",
        "-v",
        action="store_true",
        help="print every figure of every run (default: a summary and what moved)",
    )
    s.set_defaults(func=cmd_suite)

    w = sub.add_parser("sweep", help="grid x seeds of one scenario")
    w.add_argument(
        "scenario",
        help="a sweep or scenario YAML file, or a shipped sweep's or scenario's name "
        "(`unimoto list`)",
    )
    w.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="a dotted key and the values it takes, added to the file's `grid:` (or replacing "
        "its axis of that key); the axes make a cartesian product",
    )
    w.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=_SET_HELP)
    w.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="seeds per cell: seed, seed+1, ... (default: the file's `seeds:`, else 1)",
    )
    w.add_argument("--jobs", type=_jobs, default=1, help="parallel worker processes (default 1)")
    w.add_argument(
        "--pool",
        choices=["local", "ray"],
        default="local",
        help="local process pool, or Ray tasks (the ray extra)",
    )
    _backend_option(w)
    w.add_argument("--address", default=None, help="Ray cluster address (default: local Ray)")
    w.add_argument("--out", default="runs/sweep", help="output directory (default runs/sweep/)")
    w.set_defaults(func=cmd_sweep)

    mg = sub.add_parser("margin", help="bisection for the largest value of a key a run survives")
    mg.add_argument("scenario", help="a scenario YAML file, or a shipped scenario's name")
    mg.add_argument(
        "--vary",
        required=True,
        metavar="KEY",
        help="the dotted key varied (e.g. disturbance.perturbations.0.impulse.1)",
    )
    mg.add_argument("--range", required=True, nargs=2, type=float, metavar=("LO", "HI"))
    mg.add_argument("--seeds", type=int, default=3, help="seeds seed..seed+N-1, worst case")
    mg.add_argument("--tol", type=float, default=0.05, help="relative bracket (default 0.05)")
    mg.add_argument(
        "--step",
        type=float,
        default=None,
        help="probe whole multiples of STEP only (a latency: the control period); "
        "the bracket is then margin and margin + STEP",
    )
    mg.add_argument(
        "--smallest",
        action="store_true",
        help="the smallest value that survives (a key survival grows with: an ice "
        "patch's mu); the bracket is margin passes, margin / (1 + tol) fails",
    )
    mg.add_argument(
        "--late-rmse",
        action="append",
        default=[],
        metavar="STATE=MAX",
        help="survival also needs this state's late RMSE at most MAX",
    )
    mg.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=_SET_HELP)
    mg.add_argument("--jobs", type=_jobs, default=1, help="parallel worker processes (default 1)")
    mg.add_argument(
        "--pool",
        choices=["local", "ray"],
        default="local",
        help="a probe's seeds on local processes, or as Ray tasks (the ray extra)",
    )
    mg.add_argument("--address", default=None, help="Ray cluster address (default: local Ray)")
    mg.add_argument("--out", default="runs/margin", help="output directory (default runs/margin/)")
    _backend_option(mg)
    mg.set_defaults(func=cmd_margin)

    ls = sub.add_parser("list", help="the shipped scenarios and sweeps, one line each")
    ls.set_defaults(func=cmd_list)

    i = sub.add_parser("inspect", help="describe a RUN.rrd or RUN.json")
    i.add_argument("path", help="a recording (.rrd) or a metrics file (.json) of a run")
    i.set_defaults(func=cmd_inspect)

    pl = sub.add_parser("plot", help="PNG figures of a run")
    pl.add_argument("path", help="the run's metrics file (RUN.json) or its arrays (RUN.npz)")
    pl.add_argument("--out", default=None, help="output directory (default: beside RUN.json)")
    pl.set_defaults(func=cmd_plot)

    b = sub.add_parser("bench", help="benchmark ratios measured side by side")
    b.add_argument("--out", default=None, help="write the figures to this JSON file")
    b.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    b.add_argument("--riccati", action="store_true", help="only the Riccati solver table")
    b.add_argument(
        "--only",
        default=None,
        metavar="PART,...",
        help="only these parts: riccati, cold (the cold start, fresh cache folders), warm, "
        "vehicles, dispatch, gym (the Gymnasium step overhead), sweep, memory (default: all)",
    )
    b.set_defaults(func=cmd_bench)

    c = sub.add_parser("compare", help="several runs side by side: one table, one PNG")
    c.add_argument("runs", nargs="+", metavar="RUN.json", help="metrics files of the runs")
    c.add_argument(
        "--png",
        default=None,
        help="the figure's file, or a folder for DIR/compare.png (default: beside the first run)",
    )
    c.add_argument("--no-png", action="store_true", help="print the table only")
    c.add_argument("--labels", default=None, help="comma-separated labels, one per run")
    c.add_argument(
        "--metrics",
        default=None,
        help="comma-separated: rmse,late_rmse,max_abs_error,estimation_rmse",
    )
    c.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    c.set_defaults(func=cmd_compare)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ScenarioError as exc:
        print(f"unimoto: error: {exc}", file=sys.stderr)
        return 2
    except UnimotoError as exc:
        print(f"unimoto: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C outside a run's own handler (start-up, a suite's pool)
        print("unimoto: interrupted (files already written are whole)", file=sys.stderr)
        return 128 + 2
    except BrokenPipeError:  # the reader went away (`unimoto run ... | head`): outputs are written
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 128 + 13  # SIGPIPE, as a shell reports it
    except OSError as exc:  # the file system failed under a run (a full disk): one line
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"unimoto: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1


def command() -> NoReturn:
    """The `unimoto` executable (and `python -m unimoto`): `main`, then `leave`."""
    leave(main())


def leave(code: int) -> NoReturn:
    """Exit with `code`, skipping the interpreter's teardown.

    Tearing the interpreter down after a run takes 0.3-0.4 s (freeing the modules, the
    compiled kernels and MuJoCo's models object by object) and writes nothing the run needs:
    every file is complete, closed and renamed into place before `main` returns. The exit
    handlers still run (Rerun's shutdown, logging, temporary folders), then the standard
    streams are flushed. While another thread runs, the normal exit is taken: it joins them.
    """
    if threading.active_count() > 1:
        sys.exit(code)
    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):  # a closed pipe or stream: nothing more can go out
                pass
        os._exit(code)


if __name__ == "__main__":
    command()
