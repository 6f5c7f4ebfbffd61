"""The process pool of the suite and the local sweep backend.

A new worker must not pay the seconds a fresh interpreter needs to import MuJoCo,
Rerun and SciPy: the parent imports the harness once and the workers are forked
from it, so they start with everything loaded. Forking is only safe from a
single-threaded process; when the parent already runs threads (a progress bar's
monitor, Ray), the workers come from a fork server that preloads the same modules.
Each worker keeps its compiled MuJoCo plants between runs (harness/build.py caches
them per process).
"""

from __future__ import annotations

import importlib
import multiprocessing
import threading
from concurrent.futures import ProcessPoolExecutor

PRELOAD = ("unimoto.harness.run", "unimoto.harness.build", "unimoto.harness.output.recording")


def process_pool(workers: int) -> ProcessPoolExecutor:
    for name in PRELOAD:
        importlib.import_module(name)
    if threading.active_count() == 1:
        fork = multiprocessing.get_context("fork")
        return ProcessPoolExecutor(max_workers=workers, mp_context=fork)
    server = multiprocessing.get_context("forkserver")
    server.set_forkserver_preload(list(PRELOAD))
    return ProcessPoolExecutor(max_workers=workers, mp_context=server)
