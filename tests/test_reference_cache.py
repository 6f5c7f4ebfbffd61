"""References are built once per configuration for the owner of a PlantCache."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from unimoto.harness.build import build
from unimoto.harness.plants.cache import PlantCache
from unimoto.harness.run import run
from unimoto.harness.scenario import load_named


def test_reference_built_once_and_runs_identical(tmp_path: Path) -> None:
    plants = PlantCache()
    scn = load_named("motorcycle_lane_change", ["duration=2"])
    t0 = time.perf_counter()
    first = build(scn, plants).reference
    t1 = time.perf_counter()
    heavier = load_named("motorcycle_lane_change", ["duration=2", "plant.mass_scale=1.2"])
    again = build(heavier, plants).reference  # another plant, the same reference settings
    t2 = time.perf_counter()
    assert again is first and len(plants.references) == 1
    assert t2 - t1 < 0.5 * (t1 - t0)  # no second boundary-value solve
    other = build(load_named("motorcycle_circle", ["duration=2"]), plants).reference
    assert other is not first and len(plants.references) == 2
    a = run(scenario=scn, out_dir=tmp_path / "a", plants=plants)
    b = run(scenario=scn, out_dir=tmp_path / "b")  # no cache: built afresh
    assert np.array_equal(a.arrays.x, b.arrays.x) and a.metrics["rmse"] == b.metrics["rmse"]
