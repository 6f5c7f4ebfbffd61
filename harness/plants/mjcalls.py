"""MuJoCo's mj_step, mj_kinematics and mju_quat2Mat as kernel primitives.

A kernel calls them with the addresses of an MjModel and an MjData (their `_address`): the
same C functions the Python bindings call, on the same structures, so the simulation is
the one the bindings would step. From Python they are ctypes calls, inside a compiled
entry ExternalFunctions registered with LLVM (models/primitives.py `external`), so a plant
step written once runs on both backends.

A MuJoCo error (mju_error) raised inside such a call cannot reach Python through a
kernel; the plants call these only on models the bindings have built and stepped, in
steps that warn (mjWARN_*) instead of failing.
"""

from __future__ import annotations

import ctypes
import glob
import os

import mujoco

from unimoto.models.primitives import address, external


def _library() -> ctypes.CDLL:
    """The MuJoCo library the bindings load (already in the process: dlopen returns it)."""
    here = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(glob.glob(os.path.join(here, pattern)))
        if found:
            return ctypes.CDLL(found[0])
    raise ImportError(f"no MuJoCo library beside {mujoco.__file__}")


_LIB = _library()


def _function(name: str, n: int):  # type: ignore[no-untyped-def]
    addr = address(_LIB, name)
    if not addr:
        raise ImportError(f"the MuJoCo library has no {name}")
    return external(f"unimoto_{name}", addr, n)


# (const mjModel*, mjData*) -> void, the pointers passed as integers.
mj_step = _function("mj_step", 2)
mj_kinematics = _function("mj_kinematics", 2)
# (mjtNum res[9], const mjtNum quat[4]) -> void
mju_quat2Mat = _function("mju_quat2Mat", 2)
