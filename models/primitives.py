"""The primitives whose Python and compiled implementations differ, each under one name.

A kernel (models/kernel.py) calls `tan`, `arctan2`, `arcsin`, `power` and C functions by
address (`external`). From Python each is the routine numpy or the C library runs; inside
a compiled entry numba's `overload` puts in the same routine, so the two backends give the
same numbers:

- numpy evaluates `np.tan`, `np.arctan2` and `np.arcsin` of a float64 with Intel's SVML
  where the CPU has AVX-512 (`__svml_tan8_ha`, ... exported by numpy's _multiarray_umath),
  else with the C library. numba's own tan, atan2 and asin are the C library's, and differ
  from SVML in the last bit now and then (tan in about 0.6 % of arguments, atan2 and asin
  in about 8 %), which a chaotic run amplifies. The compiled forms here call numpy's
  routines, registered with LLVM under names of this module (`llvmlite.binding.add_symbol`),
  which numba's disk cache accepts.
- `power(x, y)` is the C library's pow on both backends (LLVM would turn pow(x, 2.0) into
  x * x, which differs from pow in the last bit in about 0.1 % of arguments).
- `external(symbol, address, n)`: a C function of n pointer-sized integer arguments and no
  result (LAPACK's Fortran calling convention, MuJoCo's mj_step): ctypes from Python, an
  ExternalFunction in compiled code.

sin, cos, sqrt and hypot are the C library's in numpy and in numba alike.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import glob
import math
import os
from collections.abc import Callable
from typing import Any

import llvmlite.binding as llvm
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic, overload

_LIBM = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6")
_LIBC = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")


def address(lib: ctypes.CDLL, name: str) -> int | None:
    """The address of the C function `name` of lib (None where it has none)."""
    try:
        return ctypes.cast(getattr(lib, name), ctypes.c_void_p).value
    except AttributeError:
        return None


def _host_has_avx512() -> bool:
    return bool(llvm.get_host_cpu_features().get("avx512f", False))


def _svml_address(name: str) -> int | None:
    """Address of numpy's SVML routine `name` when numpy uses SVML on this CPU, else None."""
    if not _host_has_avx512():
        return None
    here = os.path.join(os.path.dirname(np.__file__), "_core", "_multiarray_umath*.so")
    for path in glob.glob(here):
        addr = address(ctypes.CDLL(path), name)
        if addr:
            return addr
    return None


# ------------------------------------------------------------------ C functions by address


def external(symbol: str, addr: int, n: int) -> Callable[..., None]:
    """The C function at addr, of n intp arguments and no result, as a kernel primitive."""
    llvm.add_symbol(symbol, addr)
    compiled: Any = types.ExternalFunction(symbol, types.void(*([types.intp] * n)))
    cfunc = ctypes.CFUNCTYPE(None, *([ctypes.c_ssize_t] * n))(addr)
    args = ", ".join(f"a{i}" for i in range(n))
    scope: dict[str, Any] = {"cfunc": cfunc, "compiled": compiled}
    exec(f"def call({args}):\n    cfunc({args})\n", scope)  # noqa: S102  (fixed arity)
    exec(f"def impl({args}):\n    compiled({args})\n", scope)  # noqa: S102
    exec(f"def typing({args}):\n    return impl\n", scope)  # noqa: S102
    call = scope["call"]
    call.__name__ = call.__qualname__ = symbol
    overload(call)(scope["typing"])
    return call  # type: ignore[no-any-return]


# ------------------------------------------------------------------ the clock

_clock_addr = address(_LIBC, "clock_gettime") or 0
llvm.add_symbol("unimoto_clock_gettime", _clock_addr)
_clock_compiled: Any = types.ExternalFunction(
    "unimoto_clock_gettime", types.int32(types.int32, types.intp)
)
_clock_py = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int, ctypes.c_ssize_t)(_clock_addr)
CLOCK_MONOTONIC = 1


def clock_gettime(clock: int, ts_addr: int) -> int:
    """POSIX clock_gettime(clock, ts) with ts a timespec at ts_addr."""
    return int(_clock_py(clock, ts_addr))


@overload(clock_gettime)
def _clock_gettime_ov(clock, ts_addr):  # type: ignore[no-untyped-def]
    return lambda clock, ts_addr: _clock_compiled(clock, ts_addr)


# ------------------------------------------------------------------ pow

llvm.add_symbol("unimoto_libm_pow", address(_LIBM, "pow") or 0)
_pow_compiled: Any = types.ExternalFunction(
    "unimoto_libm_pow", types.float64(types.float64, types.float64)
)


def power(x: float, y: float) -> float:
    """x ** y by the C library's pow, on both backends."""
    return math.pow(x, y)


@overload(power)
def _power_ov(x, y):  # type: ignore[no-untyped-def]
    return lambda x, y: _pow_compiled(x, y)


# ------------------------------------------------------------------ tan, arctan2, arcsin

for _name in ("tan", "atan2", "asin"):
    llvm.add_symbol(f"unimoto_libm_{_name}", address(_LIBM, _name) or 0)
_SVML = {name: _svml_address(f"__svml_{name}_ha") for name in ("tan8", "atan28", "asin8")}
USE_SVML = bool(_SVML["tan8"])
if USE_SVML:
    for _name, _addr in _SVML.items():
        llvm.add_symbol(f"unimoto_svml_{_name}_ha", _addr or 0)

_libm_tan: Any = types.ExternalFunction("unimoto_libm_tan", types.float64(types.float64))
_libm_atan2: Any = types.ExternalFunction(
    "unimoto_libm_atan2", types.float64(types.float64, types.float64)
)
_libm_asin: Any = types.ExternalFunction("unimoto_libm_asin", types.float64(types.float64))


def _lane0(builder: Any, symbol: str, values: list[Any]) -> Any:
    """Lane 0 of the 8-lane SVML routine `symbol` called on `values` (other lanes 1)."""
    vec = ir.VectorType(ir.DoubleType(), 8)
    fn = cgutils.get_or_insert_function(
        builder.module, ir.FunctionType(vec, [vec] * len(values)), symbol
    )
    lane0 = ir.Constant(ir.IntType(32), 0)
    lanes = [builder.insert_element(ir.Constant(vec, [1.0] * 8), v, lane0) for v in values]
    return builder.extract_element(builder.call(fn, lanes), lane0)


@intrinsic  # type: ignore[misc]
def _svml_tan(typingctx, x):  # type: ignore[no-untyped-def]
    """numpy's tan of one float64 (__svml_tan8_ha, lane 0)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return _lane0(builder, "unimoto_svml_tan8_ha", list(args))

    return types.float64(types.float64), codegen


@intrinsic  # type: ignore[misc]
def _svml_atan2(typingctx, y, x):  # type: ignore[no-untyped-def]
    """numpy's arctan2 of two float64s (__svml_atan28_ha, lane 0)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return _lane0(builder, "unimoto_svml_atan28_ha", list(args))

    return types.float64(types.float64, types.float64), codegen


@intrinsic  # type: ignore[misc]
def _svml_asin(typingctx, x):  # type: ignore[no-untyped-def]
    """numpy's arcsin of a float64 (__svml_asin8_ha, lane 0)."""

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return _lane0(builder, "unimoto_svml_asin8_ha", list(args))

    return types.float64(types.float64), codegen


def tan(x: float) -> float:
    """np.tan of a float64."""
    return float(np.tan(x))


def arctan2(y: float, x: float) -> float:
    """np.arctan2 of float64 scalars."""
    return float(np.arctan2(y, x))


def arcsin(x: float) -> float:
    """np.arcsin of a float64."""
    return float(np.arcsin(x))


@overload(tan)
def _tan_ov(x):  # type: ignore[no-untyped-def]
    if USE_SVML:
        return lambda x: _svml_tan(x)
    return lambda x: _libm_tan(x)


@overload(arctan2)
def _arctan2_ov(y, x):  # type: ignore[no-untyped-def]
    if USE_SVML:
        return lambda y, x: _svml_atan2(y, x)
    return lambda y, x: _libm_atan2(y, x)


@overload(arcsin)
def _arcsin_ov(x):  # type: ignore[no-untyped-def]
    if USE_SVML:
        return lambda x: _svml_asin(x)
    return lambda x: _libm_asin(x)
