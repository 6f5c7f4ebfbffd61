"""numpy's scalar tan, arctan2, arcsin and power, for kernels that must give numpy's
numbers bit for bit.

numpy evaluates `np.tan` on float64 with Intel's SVML where the CPU has AVX-512
(`__svml_tan8_ha`, exported by numpy's _multiarray_umath), and a float64 scalar's `x**k`
with the C library's pow. numba's own tan is the C library's, and LLVM turns pow(x, 2.0)
into x * x; both differ from numpy in the last bit now and then (tan in about 0.6 % of
arguments, x**2 in about 0.1 %), which a chaotic run can amplify. `tan` and `power` here
call the very routines numpy calls, under names LLVM does not know (so it cannot rewrite
them) and that numba's disk cache accepts (`llvmlite.binding.add_symbol`).

numpy's arctan2 and arcsin take the same route (`__svml_atan28_ha`, `__svml_asin8_ha`:
numba's, the C library's, differ in about 8 % of arguments); its sin, cos, sqrt and
hypot are the C library's, as numba's are.

Without SVML (no AVX-512, or a numpy built without it) `tan`, `arctan2` and `arcsin` are
the C library's, as numpy's are then.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import glob
import os
from typing import Any

import llvmlite.binding as llvm
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_LIBM = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")


def _address(lib: ctypes.CDLL, name: str) -> int | None:
    try:
        return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
    except AttributeError:
        return None


def _svml_address(name: str = "__svml_tan8_ha") -> int | None:
    """Address of numpy's SVML routine `name` when numpy uses SVML on this CPU, else None."""
    if not _host_has_avx512():
        return None
    here = os.path.join(os.path.dirname(np.__file__), "_core", "_multiarray_umath*.so")
    for path in glob.glob(here):
        addr = _address(ctypes.CDLL(path), name)
        if addr:
            return addr
    return None


def _host_has_avx512() -> bool:
    return bool(llvm.get_host_cpu_features().get("avx512f", False))


llvm.add_symbol("unimoto_libm_pow", _address(_LIBM, "pow") or 0)
for _name in ("tan", "atan2", "asin"):
    llvm.add_symbol(f"unimoto_libm_{_name}", _address(_LIBM, _name) or 0)
_SVML = _svml_address()
if _SVML:
    llvm.add_symbol("unimoto_svml_tan8_ha", _SVML)
    for _name in ("atan28", "asin8"):
        llvm.add_symbol(f"unimoto_svml_{_name}_ha", _svml_address(f"__svml_{_name}_ha") or 0)
USE_SVML = bool(_SVML)

power: Any = numba.types.ExternalFunction(
    "unimoto_libm_pow", types.float64(types.float64, types.float64)
)
_libm_tan: Any = numba.types.ExternalFunction("unimoto_libm_tan", types.float64(types.float64))


@intrinsic  # type: ignore[misc]
def _svml_tan(typingctx, x):  # type: ignore[no-untyped-def]
    """Lane 0 of __svml_tan8_ha((x, 0, ..., 0)): numpy's tan of one float64."""
    sig = types.float64(types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        vec = ir.VectorType(ir.DoubleType(), 8)
        fn = cgutils.get_or_insert_function(
            builder.module, ir.FunctionType(vec, [vec]), "unimoto_svml_tan8_ha"
        )
        lane0 = ir.Constant(ir.IntType(32), 0)
        v = builder.insert_element(ir.Constant(vec, [0.0] * 8), args[0], lane0)
        return builder.extract_element(builder.call(fn, [v]), lane0)

    return sig, codegen


if USE_SVML:

    @numba.njit(cache=True)
    def tan(x: float) -> float:
        """np.tan(x) for a float64 x, bit for bit."""
        return _svml_tan(x)  # type: ignore[no-any-return, call-arg]

else:

    @numba.njit(cache=True)
    def tan(x: float) -> float:
        """np.tan(x) for a float64 x, bit for bit."""
        return _libm_tan(x)  # type: ignore[no-any-return]


_libm_atan2: Any = numba.types.ExternalFunction(
    "unimoto_libm_atan2", types.float64(types.float64, types.float64)
)
_libm_asin: Any = numba.types.ExternalFunction("unimoto_libm_asin", types.float64(types.float64))


def _lanes(builder: Any, symbol: str, values: list[Any]) -> Any:
    """Lane 0 of the 8-lane SVML routine `symbol` called on `values` (other lanes 1)."""
    vec = ir.VectorType(ir.DoubleType(), 8)
    fn = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(vec, [vec] * len(values)), symbol
    )
    lane0 = ir.Constant(ir.IntType(32), 0)
    lanes = [builder.insert_element(ir.Constant(vec, [1.0] * 8), v, lane0) for v in values]
    return builder.extract_element(builder.call(fn, lanes), lane0)


@intrinsic  # type: ignore[misc]
def _svml_atan2(typingctx, y, x):  # type: ignore[no-untyped-def]
    """numpy's arctan2 of two float64s (__svml_atan28_ha, lane 0)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return _lanes(builder, "unimoto_svml_atan28_ha", list(args))

    return types.float64(types.float64, types.float64), codegen


@intrinsic  # type: ignore[misc]
def _svml_asin(typingctx, x):  # type: ignore[no-untyped-def]
    """numpy's arcsin of a float64 (__svml_asin8_ha, lane 0)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return _lanes(builder, "unimoto_svml_asin8_ha", list(args))

    return types.float64(types.float64), codegen


if USE_SVML:

    @numba.njit(cache=True)
    def arctan2(y: float, x: float) -> float:
        """np.arctan2(y, x) for float64 scalars, bit for bit."""
        return _svml_atan2(y, x)  # type: ignore[no-any-return, call-arg]

    @numba.njit(cache=True)
    def arcsin(x: float) -> float:
        """np.arcsin(x) for a float64 x, bit for bit."""
        return _svml_asin(x)  # type: ignore[no-any-return, call-arg]

else:

    @numba.njit(cache=True)
    def arctan2(y: float, x: float) -> float:
        """np.arctan2(y, x) for float64 scalars, bit for bit."""
        return _libm_atan2(y, x)  # type: ignore[no-any-return]

    @numba.njit(cache=True)
    def arcsin(x: float) -> float:
        """np.arcsin(x) for a float64 x, bit for bit."""
        return _libm_asin(x)  # type: ignore[no-any-return]
