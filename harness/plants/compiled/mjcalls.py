"""MuJoCo's mj_step and mj_kinematics, callable from a compiled kernel.

A kernel calls them by address with the MjModel's and MjData's addresses (`_address` of the
Python objects): the same C functions the Python bindings call, on the same structures,
so the simulation is the one the bindings would step. The addresses are registered with
llvmlite under names of this module's own, which numba's disk cache accepts.

A MuJoCo error (mju_error) raised inside such a call cannot reach Python through the
kernel; the plants call these only on models the bindings have stepped, in steps that
warn (mjWARN_*) instead of failing.
"""

from __future__ import annotations

import ctypes
import glob
import os
from typing import Any

import llvmlite.binding as llvm
import mujoco
from numba import types


def _library() -> ctypes.CDLL:
    """The MuJoCo library the bindings load (already in the process: dlopen returns it)."""
    here = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco.dll"):
        found = sorted(glob.glob(os.path.join(here, pattern)))
        if found:
            return ctypes.CDLL(found[0])
    raise ImportError(f"no MuJoCo library beside {mujoco.__file__}")


_LIB = _library()
for _name in ("mj_step", "mj_kinematics"):
    llvm.add_symbol(f"unimoto_{_name}", ctypes.cast(getattr(_LIB, _name), ctypes.c_void_p).value)

# (const mjModel*, mjData*) -> void, the pointers passed as integers.
mj_step: Any = types.ExternalFunction("unimoto_mj_step", types.void(types.intp, types.intp))
mj_kinematics: Any = types.ExternalFunction(
    "unimoto_mj_kinematics", types.void(types.intp, types.intp)
)
