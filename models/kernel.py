"""One source, two backends: how an algorithm is written once and run compiled or as written.

Every algorithm of the package (a model's f and Jacobians, the Riccati solve, a control
law, a filter step, a plant step, a loop stage) is a plain Python function over numpy
arrays and scalars, in the subset of Python that numba compiles, marked `@kernel`.
Called from Python it runs as written: that is the *interpreted* backend, for debugging
and for plugins. Referenced from a compiled entry (`Entry`), numba compiles it into that
entry: the *compiled* backend. There is no second copy of any algorithm.

Where the two backends must differ (numpy's SVML tan, the C library's pow, LAPACK and
MuJoCo by address, the clock) a primitive has one name and two implementations
(models/primitives.py): numba's `overload` picks the compiled one inside an entry.

The disk cache (numba's `cache=True`) lives in a user cache folder, one sub-folder per
hash of the package's sources (models/numba_env.py): numba checks only the stamp of the file
of the function it loads, not the files of the kernels compiled into it, so a change
anywhere starts a fresh folder. The folder does not depend on where the package is
installed (models/cache.py), so a second install of the same sources loads it.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import Any, Literal, TypeVar

Backend = Literal["compiled", "interpreted"]
BACKENDS: tuple[Backend, ...] = ("compiled", "interpreted")
DEFAULT_BACKEND: Backend = "compiled"
# What a run may ask for: a backend, or "auto": compiled when the disk cache holds the
# compiled step, else interpreted for this run while another process fills the cache.
BackendChoice = Literal["auto", "compiled", "interpreted"]
BACKEND_CHOICES: tuple[BackendChoice, ...] = ("auto", "compiled", "interpreted")

F = TypeVar("F", bound=Callable[..., Any])

# numba's cache folder and optimization level were set when the models package was
# imported (models/numba_env.py), before anything imported numba.
import numba  # noqa: E402
from numba.core.caching import NullCache  # noqa: E402
from numba.extending import register_jitable  # noqa: E402

from unimoto.models import cache as _cache  # noqa: E402

_cache.install()


_MARKED: set[Callable[..., Any]] = set()


def kernel(fn: F) -> F:
    """Mark fn as an algorithm of the one source and return it unchanged.

    From Python, fn runs as written (the interpreted backend). Inside a compiled entry
    numba compiles it, with the kernels it calls, into that entry.
    """
    if fn not in _MARKED:
        register_jitable(fn)
        _MARKED.add(fn)
    return fn


def cache_dir() -> str:
    """Where this process's compiled entries are cached."""
    return str(getattr(numba.config, "CACHE_DIR", "") or "")


_JIT_OPTIONS: dict[str, Any] = {"fastmath": False, "error_model": "numpy"}
_uncached_said = threading.Event()


def _say_uncached() -> None:
    """Once a process: no cache folder can be written (the cache folder is neither
    writable nor warm, nor is the install's `__pycache__`: a read-only HOME and install)."""
    if not _uncached_said.is_set():
        _uncached_said.set()
        folder = cache_dir()
        why = f"{folder} cannot be written" if folder else "no cache folder is set"
        print(
            f"unimoto: compiled code cannot be cached ({why}, nor can the install's "
            "folders): it is kept for this process only; a writable XDG_CACHE_HOME keeps it",
            file=sys.stderr,
            flush=True,
        )


class Entry:
    """A kernel the loop calls from Python, on either backend.

    `entry.run(backend)` is the function to call: the kernel itself (interpreted), or its
    numba compilation (compiled; made at the first call, loaded from the disk cache when
    it is there). The first compiled call of a process that has to compile shows, on
    stderr, what it compiles and for how long.
    """

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn = fn
        self.name = f"{fn.__module__.removeprefix('unimoto.')}.{fn.__qualname__}"
        self._jit: Any = None
        self._ready = False

    def _dispatcher(self) -> Any:
        if self._jit is None:
            try:
                self._jit = numba.njit(cache=True, **_JIT_OPTIONS)(self.fn)
            except RuntimeError as exc:  # numba: "cannot cache function ...: no locator"
                if "cannot cache" not in str(exc):
                    raise
                _say_uncached()
                self._jit = numba.njit(cache=False, **_JIT_OPTIONS)(self.fn)
        return self._jit

    def run(self, backend: Backend) -> Callable[..., Any]:
        """The function that runs this entry on `backend` (compiled: numba's dispatcher,
        which types its arguments at every call; the first call of a process shows what it
        compiles)."""
        if backend == "interpreted":
            return self.fn
        jit = self._dispatcher()
        if not self._ready:
            return self._first_call
        return jit  # type: ignore[no-any-return]

    def caller(self, backend: Backend, *args: Any) -> Callable[..., Any]:
        """The function that runs this entry on `backend` for calls whose arguments have the
        numba types of `args` (the loop's: the same records every step).

        Compiled, it is the compiled overload's own entry point (the same machine code the
        dispatcher calls), loaded or compiled here: it skips the dispatcher's typing of
        every argument at every call, which for a step's records (NamedTuples of arrays)
        costs more than the rest of the call. Arguments of other types must not be passed
        to it: it does not check them."""
        if backend == "interpreted":
            return self.fn
        self.compile(*args)
        return self._jit.overloads[self.signature(*args)].entry_point  # type: ignore[no-any-return]

    def signature(self, *args: Any) -> tuple[Any, ...]:
        """The numba types of a call with these arguments."""
        jit = self._dispatcher()
        return tuple(jit.typeof_pyval(a) for a in args)

    def load(self, *args: Any) -> bool:
        """Whether the compiled entry for these arguments is ready in this process, loading
        it from the disk cache where it is there; compiles nothing."""
        jit = self._dispatcher()
        sig = self.signature(*args)
        if sig in jit.overloads:
            return True
        try:
            cres = jit._cache.load_overload(sig, jit.targetctx)
        except Exception as exc:  # noqa: BLE001  (a truncated or corrupted cache file)
            self._forget_cache(jit, exc)
            return False
        if cres is None:
            return False
        jit.targetctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
        jit.add_overload(cres)
        return True

    def _forget_cache(self, jit: Any, exc: BaseException) -> None:
        """An unreadable cache entry: say so in one line, and empty its index (numba's
        own compile would read it again and raise), or, where the folder cannot be
        written, compile without the disk cache."""
        print(
            f"unimoto: the compiled-code cache of {self.name} is unreadable "
            f"({type(exc).__name__}); compiling it again",
            file=sys.stderr,
            flush=True,
        )
        try:
            jit._cache.flush()
        except OSError:
            jit._cache = NullCache()

    def compile(self, *args: Any) -> None:
        """Load (from the disk cache) or compile the entry for these arguments without
        calling it, with a progress line on stderr when that takes over a second."""
        jit = self._dispatcher()
        sig = self.signature(*args)
        if sig not in jit.overloads:
            with _Progress(self.name, cached=True):
                found = self.load(*args)
            if not found:
                with _Progress(self.name):
                    jit.compile(sig)
        self._ready = True

    def _first_call(self, *args: Any) -> Any:
        """The compiled entry's first call: load or compile it (with a progress line), then
        call it; later calls through this wrapper go straight to the compiled code."""
        if not self._ready:
            self.compile(*args)
        return self._jit(*args)

    @property
    def compiled_signatures(self) -> int:
        """How many signatures of this entry this process compiled or loaded."""
        return 0 if self._jit is None else len(self._jit.signatures)

    @property
    def cache_misses(self) -> int:
        """How many of them were compiled (not found in the disk cache)."""
        return 0 if self._jit is None else sum(self._jit.stats.cache_misses.values())


def entry(fn: F) -> Entry:
    """The `Entry` of the kernel fn (marked `@kernel` too, so other kernels may call it)."""
    kernel(fn)
    return Entry(fn)


class _Progress:
    """A line on stderr while a compile takes longer than a second: what, and how long."""

    DELAY_S = 1.0

    def __init__(self, name: str, cached: bool = False) -> None:
        self.name = name
        self.verb = "loading" if cached else "compiling"
        self._done = threading.Event()
        self._shown = False
        self._t0 = 0.0

    def __enter__(self) -> _Progress:
        self._t0 = time.perf_counter()
        self._thread = threading.Thread(target=self._tick, daemon=True)
        self._thread.start()
        return self

    def _tick(self) -> None:
        tty = sys.stderr.isatty()
        while not self._done.wait(self.DELAY_S if not self._shown else 1.0):
            s = time.perf_counter() - self._t0
            if not self._shown:
                once = "from" if self.verb == "loading" else "once; cached in"
                print(
                    f"unimoto: {self.verb} {self.name} ({once} {cache_dir()})",
                    file=sys.stderr,
                    flush=True,
                    end="" if tty else "\n",
                )
                self._shown = True
            elif tty:
                print(f"\runimoto: {self.verb} {self.name}: {s:.0f} s", end="", file=sys.stderr)

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        self._thread.join()
        if self._shown:
            s = time.perf_counter() - self._t0
            lead = "\r" if sys.stderr.isatty() else ""
            done = "loaded" if self.verb == "loading" else "compiled"
            print(f"{lead}unimoto: {done} {self.name} in {s:.1f} s", file=sys.stderr, flush=True)


def generic(name: str, nargs: int) -> Any:
    """A kernel of nargs arguments that runs the implementation registered for the type of
    its first argument (a record, a NamedTuple class): `impl = generic(...)`, then
    `@impl.register(Record)` over each implementation (a kernel of the same arguments).

    From Python it looks the type up; in a compiled entry numba picks the implementation
    when it types the call, so an entry compiles only the implementations its records use.
    """
    from numba.core import types as nbtypes
    from numba.extending import overload

    impls: dict[type, Callable[..., Any]] = {}
    args = ", ".join(f"a{i}" for i in range(nargs))
    scope: dict[str, Any] = {"impls": impls}
    exec(f"def call({args}):\n    return impls[type(a0)]({args})\n", scope)  # noqa: S102
    call = scope["call"]
    call.__name__ = call.__qualname__ = name

    def typing(*a: Any) -> Any:
        rec = a[0]
        if not isinstance(rec, nbtypes.BaseNamedTuple):
            return None
        fn = impls.get(getattr(rec, "instance_class", None))  # type: ignore[arg-type]
        if fn is None:
            return None
        local: dict[str, Any] = {"fn": fn}
        exec(f"def impl({args}):\n    return fn({args})\n", local)  # noqa: S102
        return local["impl"]

    exec(f"def typing_fixed({args}):\n    return typing({args})\n", (g := {"typing": typing}))  # noqa: S102
    overload(call)(g["typing_fixed"])

    def register(cls: type) -> Callable[[F], F]:
        def deco(fn: F) -> F:
            kernel(fn)
            impls[cls] = fn
            return fn

        return deco

    call.register = register
    return call
