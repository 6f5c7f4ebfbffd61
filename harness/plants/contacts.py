"""MjData's contacts as arrays a kernel reads: the count ncon and the geom pairs.

The motorcycle's failure test reads the contacts of the last physics step inside the
loop's compiled call, where the bindings' `d.contact` cannot be called. Two views of
MjData's memory stand in for it, made once per MjData:

- ncon: the int field that follows `timer[mjNTIMER]` in mjData (mjdata.h), which the
  bindings expose as a strided view (`d.timer.duration`); the view ends where ncon is.
- geom (rows x 2): contact[i].geom of MjData's contact array, with its stride
  sizeof(mjContact). The contacts are the first thing in MjData's arena, whose place is
  fixed for the life of the MjData (`mj_makeData` allocates it once), so the address the
  bindings give while a contact exists holds at every later step. Only rows < ncon are
  meaningful; a kernel reads no further.

`contact_views` checks both against the bindings before it returns them, and
tests/test_plant_contacts.py compares them with `d.contact.geom` at every step of runs.
Each view keeps its MjData alive, as the bindings' own arrays do.
"""

from __future__ import annotations

import ctypes

import mujoco
import numpy as np


class ContactLayoutError(RuntimeError):
    """The MjData layout is not the one these views assume (another MuJoCo version)."""


def contact_views(m: mujoco.MjModel, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """(ncon (1,) int32, geom (rows x 2) int32): views of d's contact count and pairs.

    d must have a contact now (a vehicle resting on the ground after mj_forward): that is
    when the bindings give the contact array's address.
    """
    if d.ncon < 1:
        raise ContactLayoutError("no contact to locate MjData's contact array by")
    timer = d.timer.duration
    ncon_at = timer.__array_interface__["data"][0] + timer.shape[0] * timer.strides[0]
    cell = (ctypes.c_int32 * 1).from_address(ncon_at)
    cell.owner = d  # type: ignore[attr-defined]  # the memory's owner outlives the view
    ncon = np.ctypeslib.as_array(cell)
    if int(ncon[0]) != d.ncon:
        raise ContactLayoutError(f"MjData's ncon is not after its timers (read {ncon[0]})")
    pairs = d.contact.geom
    stride = pairs.strides[0]  # sizeof(mjContact)
    first = pairs.__array_interface__["data"][0]
    rows = max(1, d.narena // stride)  # no more contacts fit in the arena
    raw = (ctypes.c_char * ((rows - 1) * stride + 8)).from_address(first)  # to the last pair
    raw.owner = d  # type: ignore[attr-defined]
    geom = np.ndarray((rows, 2), dtype=np.int32, buffer=raw, strides=(stride, 4))
    if not np.array_equal(geom[: d.ncon], pairs):
        raise ContactLayoutError("MjData's contact pairs are not where the bindings say")
    return ncon, geom
