"""The runs of the suite and of the local sweep backend: here, or on a process pool.

A new worker must not pay the seconds a fresh interpreter needs to import MuJoCo,
Rerun and SciPy: the parent imports the harness once and the workers are forked
from it, so they start with everything loaded. Forking is only safe from a
single-threaded process; when the parent already runs threads (a progress bar's
monitor, Ray), the workers come from a fork server that preloads the same modules.
Each worker loads the compiled step of the runs it is given from the disk cache
(models/kernel.py), or compiles it there.
Each worker process owns a PlantCache and keeps its compiled MuJoCo plants in it between
runs (`worker_plants`); a run in the parent process uses the cache its caller holds.

Never more workers than runs. SIGINT and SIGTERM (`stop_on_signals`) stop the batch: no
new run starts, each worker is sent the signal, its run in progress stops at its next
control step with status `interrupted` and writes its files as any run does, and the
workers are waited for (killed after END_WAIT_S), so none outlives the command.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from multiprocessing.connection import wait as wait_ready
from typing import Any

from unimoto.harness.loop import StopFlag
from unimoto.harness.plants.cache import PlantCache
from unimoto.models.errors import ScenarioError

PRELOAD = (
    "unimoto.harness.run",
    "unimoto.harness.build",
    "unimoto.harness.output.recording",
    "unimoto.harness.loop",
)
# How often the parent looks at its stop flag while runs are in flight [s].
POLL_S = 0.2
# How long stopped workers get to write the files of their interrupted runs [s].
END_WAIT_S = 20.0
_SIGNALS = (signal.SIGINT, signal.SIGTERM)


# The plants and the stop flag of this process when it is a worker (a pool's or a Ray
# task's): the plants made by the first task that runs in it, the flag by the pool's
# initializer; never at import.
_plants: PlantCache | None = None
_stop: StopFlag | None = None


def worker_plants() -> PlantCache:
    """The plant cache that this worker process keeps between the runs it is given."""
    global _plants
    if _plants is None:
        _plants = PlantCache()
    return _plants


def _init_worker() -> None:
    """A pool worker's start: SIGINT and SIGTERM stop its run (not the parent's handler)."""
    global _stop
    _stop = StopFlag()
    for s in _SIGNALS:
        signal.signal(s, _stop)


@contextmanager
def stop_on_signals() -> Iterator[StopFlag]:
    """SIGINT and SIGTERM set the flag instead of ending the process; restored on exit."""
    flag = StopFlag()
    old = {s: signal.signal(s, flag) for s in _SIGNALS}
    try:
        yield flag
    finally:
        for s, handler in old.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)


def process_pool(workers: int) -> ProcessPoolExecutor:
    for name in PRELOAD:
        importlib.import_module(name)
    if threading.active_count() == 1:
        fork = multiprocessing.get_context("fork")
        return ProcessPoolExecutor(max_workers=workers, mp_context=fork, initializer=_init_worker)
    server = multiprocessing.get_context("forkserver")
    server.set_forkserver_preload(list(PRELOAD))
    return ProcessPoolExecutor(max_workers=workers, mp_context=server, initializer=_init_worker)


def worker_count(jobs: int, runs: int) -> int:
    """The processes a batch of `runs` gets for --jobs `jobs`: never more than its runs."""
    return max(1, min(jobs, runs))


def _call(
    task: Callable[..., Any],
    args: tuple[Any, ...],
    plants: PlantCache | None = None,
    stop: StopFlag | None = None,
) -> Any:
    """`task(*args, plants=, stop=)` with this process's plants and flag; None once stopped."""
    plants = plants if plants is not None else worker_plants()
    stop = stop if stop is not None else _stop
    if stop is not None and stop.signum is not None:
        return None
    return task(*args, plants=plants, stop=stop)


def _outcome(fut: Future[Any]) -> Any:
    try:
        return fut.result()
    except Exception as exc:  # the worker died (a crash in native code): the caller says so
        return exc


def run_all(
    task: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    *,
    jobs: int,
    stop: StopFlag,
    done: Callable[[], None] | None = None,
) -> list[Any]:
    """`task(*call, plants=..., stop=...)` for each call, on `worker_count` processes.

    Returns the results in call order: a call that never ran (the batch was stopped) is
    None, a call whose worker died is the exception. `done` is called after each result.
    """
    results: list[Any] = [None] * len(calls)
    workers = worker_count(jobs, len(calls))
    if workers == 1:
        plants = PlantCache()
        for i, args in enumerate(calls):
            if stop.signum is not None:
                break
            results[i] = _call(task, args, plants, stop)
            if done is not None:
                done()
        return results
    with process_pool(workers) as pool:
        index = {pool.submit(_call, task, args): i for i, args in enumerate(calls)}
        pending = set(index)
        while pending and stop.signum is None:
            finished, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
            for fut in finished:
                results[index[fut]] = _outcome(fut)
                if done is not None:
                    done()
        if stop.signum is not None:
            end_workers(pool, stop.signum)
            for fut in pending:  # the runs that the signal interrupted
                if fut.done() and not fut.cancelled():
                    results[index[fut]] = _outcome(fut)
    return results


def end_workers(pool: ProcessPoolExecutor, signum: int) -> None:
    """Cancel the queued runs, pass `signum` to each worker and wait until all are gone."""
    # Python 3.11 has no public handle on a pool's processes (3.14 adds terminate_workers).
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.pid is not None:
            try:
                os.kill(p.pid, signum)
            except ProcessLookupError:
                pass
    left = {p.sentinel: p for p in procs}
    deadline = time.monotonic() + END_WAIT_S
    while left and (remaining := deadline - time.monotonic()) > 0:
        for ready in wait_ready(list(left), remaining):
            left.pop(ready)  # type: ignore[call-overload]
    for p in left.values():  # stuck (in native code, a compile): no file of its run is whole
        p.kill()
    wait_ready([p.sentinel for p in left.values()], 5.0)


def died(exc: BaseException) -> str:
    """One line for a run whose worker died (a crash in native code, a lost Ray task)."""
    return f"worker failed: {type(exc).__name__}: {exc}".splitlines()[0][:200]


def ray_map(
    task: Callable[..., Any],
    calls: Sequence[tuple[Any, ...]],
    *,
    workers: int,
    address: str | None,
    done: Callable[[], None] | None = None,
) -> list[Any]:
    """`task(*call)` for each call as a Ray task (one CPU each), on the cluster at `address`
    or on a local Ray of `workers` CPUs started (and shut down) here; the results in call
    order, a task whose worker died as its exception. ScenarioError (one line) without Ray."""
    try:
        import ray
    except ImportError:
        raise ScenarioError(
            "--pool ray: Ray is not installed (pip install 'unimoto[ray]')"
        ) from None
    started = False
    if not ray.is_initialized():
        import logging

        if address:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        else:
            ray.init(
                num_cpus=max(1, workers),
                include_dashboard=False,
                log_to_driver=False,
                logging_level=logging.WARNING,
            )
        started = True
    try:
        remote = ray.remote(num_cpus=1)(task)
        refs = [remote.remote(*args) for args in calls]
        index = {r: i for i, r in enumerate(refs)}
        results: list[Any] = [None] * len(calls)
        pending = list(refs)
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for r in finished:
                try:
                    results[index[r]] = ray.get(r)
                except Exception as exc:  # noqa: BLE001  (the task's worker died)
                    results[index[r]] = exc
                if done is not None:
                    done()
        return results
    finally:
        if started:
            ray.shutdown()
