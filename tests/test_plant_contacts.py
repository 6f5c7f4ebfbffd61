"""Forbidden contacts (a part other than a tyre on the ground) are checked once per control
step, from the contacts of its last physics step; here both ways are counted.

The count per physics step comes from a MuJoCo control callback, which sees the contacts of
every step (collision runs before actuation inside mj_step).
"""

from __future__ import annotations

import gc
import weakref
from pathlib import Path

import mujoco
import numpy as np
import pytest

from unimoto.harness.build import build
from unimoto.harness.plants.cache import PlantCache
from unimoto.harness.plants.contacts import ContactLayoutError, contact_views
from unimoto.harness.plants.motorcycle import MujocoMotorcyclePlant
from unimoto.harness.run import run
from unimoto.harness.scenario import load_named

ALLOWED = ("rear_tyre", "front_tyre", "ground")


def _allowed(m: mujoco.MjModel) -> np.ndarray:
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)]
    return np.array([n in ALLOWED for n in names])


def _counting(m: mujoco.MjModel, seen: list[bool]) -> None:
    allowed = _allowed(m)
    mujoco.set_mjcb_control(
        lambda _m, d: seen.append(not bool(allowed[d.contact.geom[: d.ncon]].all()))
    )


def test_a_fall_onto_the_frame_is_caught_in_the_control_step_it_starts() -> None:
    plant = MujocoMotorcyclePlant()
    plant.reset(np.array([0, 0, 0, 0, 0.05, 5.0, 0]), np.zeros(2))
    seen: list[bool] = []
    caught = None
    _counting(plant.mjmodel, seen)
    try:
        for k in range(400):  # 4 s of 10 ms control steps, kept going past the roll limit
            plant.advance(np.zeros(2), 0.01)
            why = plant.failure()
            if why is not None and why.reason.endswith(" touched the ground"):
                caught = k
                break
    finally:
        mujoco.set_mjcb_control(None)
    assert caught is not None
    first_physics_step = seen.index(True)
    assert first_physics_step // 10 == caught  # the same control step
    assert np.all(seen[first_physics_step:])  # and the frame stays down once there


@pytest.mark.parametrize(
    "name", ["motorcycle_no_control", "motorcycle_xy_only", "motorcycle_lane_change"]
)
def test_shipped_runs_have_no_forbidden_contact_at_any_physics_step(
    name: str, tmp_path: Path
) -> None:
    """The falls and divergences of the suite end by the roll limit or NaN, never by a
    forbidden contact; per physics step and per control step both count none."""
    scn = load_named(name, ["duration=10"])
    plants = PlantCache()
    m = build(scn, plants).plant.mjmodel  # type: ignore[attr-defined]
    seen: list[bool] = []
    _counting(m, seen)
    try:
        out = run(scenario=scn, out_dir=tmp_path, plants=plants)
    finally:
        mujoco.set_mjcb_control(None)
    assert len(seen) > 100 and not any(seen)
    assert "touched the ground" not in out.metrics["message"]


def test_the_records_contact_views_are_mjdatas_contacts_at_every_step() -> None:
    """The record's ncon and contact pairs (harness/plants/contacts.py) equal the bindings'
    d.ncon and d.contact.geom after every control step of a fall onto the frame, through a
    reset and a second fall: the views stay on MjData's memory."""
    plant = MujocoMotorcyclePlant()
    d, p = plant.mjdata, plant.record
    counts = set()
    for roll_rate in (0.05, -0.08):
        plant.reset(np.array([0, 0, 0, 0, roll_rate, 5.0, 0]), np.zeros(2))
        for _ in range(300):
            plant.advance(np.zeros(2), 0.01)
            assert int(p.ncon[0]) == d.ncon
            assert np.array_equal(p.contact_geom[: d.ncon], d.contact.geom)
            counts.add(d.ncon)
    assert len(counts) > 2  # tyres only, then the frame's contacts too: counts that change
    assert p.contact_geom.shape[0] * p.contact_geom.strides[0] <= d.narena


def test_contact_views_refuse_an_mjdata_without_contacts() -> None:
    """The views are located by a contact; a bike lifted 1 m off the ground has none."""
    plant = MujocoMotorcyclePlant()
    m, d = plant.mjmodel, mujoco.MjData(plant.mjmodel)
    d.qpos[:] = plant.mjdata.qpos
    d.qpos[2] += 1.0  # the free joint's z
    mujoco.mj_forward(m, d)
    assert d.ncon == 0
    with pytest.raises(ContactLayoutError, match="no contact"):
        contact_views(m, d)


def test_the_contact_views_keep_their_mjdata_alive() -> None:
    """A record that outlives its plant still reads live memory: the views hold MjData."""
    plant = MujocoMotorcyclePlant()
    ncon, geom = plant.record.ncon, plant.record.contact_geom
    alive = weakref.ref(plant.mjdata)
    del plant
    gc.collect()
    assert alive() is not None
    assert int(ncon[0]) == alive().ncon  # type: ignore[union-attr]
    del ncon
    gc.collect()
    assert alive() is not None  # geom still holds it
    del geom
    gc.collect()
    assert alive() is None
