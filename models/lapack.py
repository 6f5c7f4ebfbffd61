"""LAPACK routines for kernels: scipy's own (scipy.linalg.cython_lapack), by address.

Each routine is a primitive (models/primitives.py `external`): from Python a ctypes call,
inside a compiled entry an ExternalFunction registered with LLVM under a fixed name (which
numba's disk cache accepts, where a ctypes pointer would be a "dynamic global"). Both call
the same function of scipy's LAPACK, the one scipy.linalg.lapack wraps, so the numbers do
not depend on the backend.

Every argument is passed as an address (Fortran calling convention, all by reference):
`a.ctypes.data` for an array, a one-element array for a scalar.
"""

from __future__ import annotations

import ctypes

import scipy.linalg.cython_lapack as _cl

from unimoto.models.primitives import external

_get_name = ctypes.pythonapi.PyCapsule_GetName
_get_name.restype = ctypes.c_char_p
_get_name.argtypes = [ctypes.py_object]
_get_ptr = ctypes.pythonapi.PyCapsule_GetPointer
_get_ptr.restype = ctypes.c_void_p
_get_ptr.argtypes = [ctypes.py_object, ctypes.c_char_p]


def _address(name: str) -> int:
    capsule = _cl.__pyx_capi__[name]  # type: ignore[attr-defined]
    addr = _get_ptr(capsule, _get_name(capsule))
    if not addr:
        raise RuntimeError(f"scipy.linalg.cython_lapack has no address for {name}")
    return int(addr)


def _routine(name: str, n: int):  # type: ignore[no-untyped-def]
    """LAPACK's `name`, of n address arguments."""
    return external(f"unimoto_lapack_{name}", _address(name), n)


dgees = _routine("dgees", 15)
dtrsen = _routine("dtrsen", 18)
dtrsyl = _routine("dtrsyl", 13)
dgesv = _routine("dgesv", 8)
dgetrf = _routine("dgetrf", 6)
dgetri = _routine("dgetri", 7)
dpotrf = _routine("dpotrf", 5)
dpotri = _routine("dpotri", 5)
dgebal = _routine("dgebal", 8)
dsyevd = _routine("dsyevd", 11)
