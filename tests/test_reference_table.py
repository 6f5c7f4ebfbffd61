"""TabulatedReference.rows: the per-time look-ups of state() and input(), done at once."""

from __future__ import annotations

import numpy as np
import pytest

from unimoto.harness.build import build
from unimoto.harness.references.table import TabulatedReference
from unimoto.harness.scenario import load_named


@pytest.mark.parametrize("name", ["motorcycle_lane_change", "unicycle_circle"])
def test_rows_equal_the_lookups_on_and_off_the_grid(name: str) -> None:
    setup = build(load_named(name, ["duration=5.0"]), None)
    dt, n = 0.01, 500
    table = TabulatedReference(setup.reference, dt=dt, n_steps=n)  # type: ignore[arg-type]
    t = np.arange(n + 3, dtype=np.float64) * dt  # the last two beyond the table
    for shift in (0.0, dt / 2, 0.0037):
        xs, us = table.rows(t + shift)
        np.testing.assert_array_equal(
            xs, np.array([table.state(k * dt + shift) for k in range(n + 3)])
        )
        np.testing.assert_array_equal(
            us, np.array([table.input(k * dt + shift) for k in range(n + 3)])
        )
