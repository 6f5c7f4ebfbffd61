"""LAPACK routines for compiled kernels: scipy's own (scipy.linalg.cython_lapack).

The function addresses are registered with LLVM under fixed names
(`llvmlite.binding.add_symbol`) and declared as numba `ExternalFunction`s: a kernel
then calls them by name, which numba's disk cache accepts (a ctypes pointer would be a
"dynamic global" and disable the cache). The symbols are registered when this module is
imported, before any cached kernel that uses them is loaded.

Every argument is passed as an address (Fortran calling convention, all by reference),
declared as intp: `a.ctypes.data` for an array, a one-element array for a scalar.
Using scipy's LAPACK (not numpy's bundled one) makes the compiled Riccati solve take
the same arithmetic as controllers/riccati.py, which calls scipy.linalg.lapack.
"""

from __future__ import annotations

import ctypes
from typing import Any

import llvmlite.binding as llvm
import numba
import scipy.linalg.cython_lapack as _cl
from numba import types

_get_name = ctypes.pythonapi.PyCapsule_GetName
_get_name.restype = ctypes.c_char_p
_get_name.argtypes = [ctypes.py_object]
_get_ptr = ctypes.pythonapi.PyCapsule_GetPointer
_get_ptr.restype = ctypes.c_void_p
_get_ptr.argtypes = [ctypes.py_object, ctypes.c_char_p]

# routine -> number of arguments (all addresses)
_ARITY = {
    "dgees": 15,
    "dtrsen": 18,
    "dtrsyl": 13,
    "dgesv": 8,
    "dpotrf": 5,
    "dpotri": 5,
    "dgebal": 8,
}


def _address(name: str) -> int:
    capsule = _cl.__pyx_capi__[name]  # type: ignore[attr-defined]
    addr = _get_ptr(capsule, _get_name(capsule))
    if not addr:
        raise RuntimeError(f"scipy.linalg.cython_lapack has no address for {name}")
    return int(addr)


def _declare(name: str) -> Any:
    symbol = f"unimoto_lapack_{name}"
    llvm.add_symbol(symbol, _address(name))
    return numba.types.ExternalFunction(symbol, types.void(*([types.intp] * _ARITY[name])))


dgees = _declare("dgees")
dtrsen = _declare("dtrsen")
dtrsyl = _declare("dtrsyl")
dgesv = _declare("dgesv")
dpotrf = _declare("dpotrf")
dpotri = _declare("dpotri")
dgebal = _declare("dgebal")
