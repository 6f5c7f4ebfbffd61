"""The process pool of the suite and the local sweep backend.

A new worker must not pay the seconds a fresh interpreter needs to import MuJoCo,
Rerun and SciPy: the parent imports the harness once and the workers are forked
from it, so they start with everything loaded. Forking is only safe from a
single-threaded process; when the parent already runs threads (a progress bar's
monitor, Ray), the workers come from a fork server that preloads the same modules.
Each worker loads the compiled step of the runs it is given from the disk cache
(models/kernel.py), or compiles it there.
Each worker process owns a PlantCache and keeps its compiled MuJoCo plants in it between
runs (`worker_plants`); a run in the parent process uses the cache its caller holds.
"""

from __future__ import annotations

import importlib
import multiprocessing
import threading
from concurrent.futures import ProcessPoolExecutor

from unimoto.harness.plants.cache import PlantCache

PRELOAD = (
    "unimoto.harness.run",
    "unimoto.harness.build",
    "unimoto.harness.output.recording",
    "unimoto.harness.loop",
)


# The plants of this process when it is a worker (a pool's or a Ray task's); made by the
# first task that runs in it (`worker_plants`), never at import.
_plants: PlantCache | None = None


def worker_plants() -> PlantCache:
    """The plant cache that this worker process keeps between the runs it is given."""
    global _plants
    if _plants is None:
        _plants = PlantCache()
    return _plants


def process_pool(workers: int) -> ProcessPoolExecutor:
    for name in PRELOAD:
        importlib.import_module(name)
    if threading.active_count() == 1:
        fork = multiprocessing.get_context("fork")
        return ProcessPoolExecutor(max_workers=workers, mp_context=fork)
    server = multiprocessing.get_context("forkserver")
    server.set_forkserver_preload(list(PRELOAD))
    return ProcessPoolExecutor(max_workers=workers, mp_context=server)
