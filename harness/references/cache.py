"""References built once per configuration, for whoever runs many scenarios in one process.

The motorcycle reference solves a boundary-value problem for its lean profile (about 80 ms,
solve_bvp); a sweep over plant parameters builds the same reference for every cell. A
`ReferenceCache` keeps one reference per key (vehicle, path, speed, size, waypoints, the
model parameters it was shaped for). A reference is immutable once built, so a reused one
gives bit-identical runs. Its owner holds it: the PlantCache of a suite, a sweep or a
worker process (harness/plants/cache.py), never module state.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

from unimoto.models.base import Reference


class ReferenceCache:
    """References by configuration key, built on first use."""

    def __init__(self) -> None:
        self._refs: dict[Hashable, Reference] = {}

    def get(self, key: Hashable, make: Callable[[], Reference]) -> Reference:
        """The reference for `key`, built by `make()` the first time."""
        ref = self._refs.get(key)
        if ref is None:
            ref = self._refs[key] = make()
        return ref

    def __len__(self) -> int:
        return len(self._refs)
