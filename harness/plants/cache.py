"""Compiled MuJoCo plants kept for reuse by whoever runs many scenarios in one process.

Compiling an MJCF and identifying the vehicle costs tens of milliseconds; a suite or a sweep
runs many scenarios on the same configuration. A `PlantCache` keeps one plant per key (what
changes the compiled model: vehicle, timestep, mass scale, geometry, payload). Its owner
holds it: a suite or sweep run in this process, or a worker process of their pool
(harness/batch/workers.py). The loop resets a plant before every run, so a reused plant
gives bit-identical results (tests/test_integration.py).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

from unimoto.harness.plants.base import Plant
from unimoto.harness.references.cache import ReferenceCache


class PlantCache:
    """Plants by configuration key, built on first use; `references` keeps the references
    built for the same owner's runs (harness/references/cache.py)."""

    def __init__(self) -> None:
        self._plants: dict[Hashable, Plant] = {}
        self.references = ReferenceCache()

    def get(self, key: Hashable, make: Callable[[], Plant]) -> Plant:
        """The plant for `key`, built by `make()` the first time."""
        plant = self._plants.get(key)
        if plant is None:
            plant = self._plants[key] = make()
        return plant

    def __len__(self) -> int:
        return len(self._plants)
