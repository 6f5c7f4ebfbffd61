"""The process pool of the suite and the local sweep backend.

Workers come from a fork server that has imported the harness (MuJoCo, Rerun,
SciPy, the models) once, so a new worker starts in milliseconds instead of the
seconds a fresh interpreter needs; each worker then keeps its compiled MuJoCo
plants between runs (harness/build.py caches them per process). A fork server
is single-threaded when it forks, unlike the parent (tqdm's monitor, Ray).
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

PRELOAD = ["harness.run", "harness.build", "harness.record"]


def process_pool(workers: int) -> ProcessPoolExecutor:
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
