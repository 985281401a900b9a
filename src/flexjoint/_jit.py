"""The package's one JIT decorator: numba.njit(cache=True), with a cache that cannot go stale.

numba keys a cached function on its own file's time stamp only, so a change
in a kernel that another file's kernel calls would leave the caller's cached
machine code stale.  We therefore keep the cache in a folder named by a hash
of the whole package's source: any change to any file gives a fresh cache.
The folder is under $NUMBA_CACHE_DIR when that is set, else under
$XDG_CACHE_HOME (or ~/.cache) /flexjoint.  ``NUMBA_DISABLE_JIT=1`` runs the
same functions as plain Python.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
import numpy as np

_PKG = Path(__file__).resolve().parent


def _source_hash() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for p in sorted(_PKG.rglob("*.py")):
        h.update(p.relative_to(_PKG).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where the compiled kernels of this exact source are cached."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "flexjoint")
    return Path(base) / f"numba-{_source_hash()}"


CACHE_DIR = str(cache_dir())


def njit(fn=None, *, inline: bool | None = None, parallel: bool = False, nrt: bool = True, ir_inline: bool = False):
    """numba.njit(cache=True) into :data:`CACHE_DIR` (the setting is restored afterwards).

    ``nrt=False`` compiles without numba's runtime (no reference counting): for the hot
    kernels, which never allocate.
    ``inline=True`` marks the function always-inline for LLVM (numba's
    ``forceinline``), so that a compiled caller holds its whole body: the
    right-hand side becomes one function that LLVM optimises as a whole.  The
    default is True for the hot (``nrt=False``) kernels: LLVM's own cost model
    had left the law, the plant and the reference as calls, and forcing them
    inline took an RK4 step of the paper loop from 1.07 to 0.56 us, with
    bit-identical results.  (numba's IR-level ``inline='always'`` gives the
    same code but compiles far slower: it copies and retypes the IR at every
    call site.)  ``parallel=True`` for the batch kernels (prange).
    ``ir_inline=True``: numba's IR-level inlining, for the few small building blocks that the
    law kernels share (controllers/adaptive.py): typed at each call site, they keep the robot
    kind as a literal, and LLVM vectorises the batch lanes through them (as a call of their own,
    typed once for an int kind, they stopped the lane loop's vectorisation).  Also for helpers
    with one or two call sites (the laws' offsets, errors, sliding variable and fast torque, the
    measurement, the record, the reference kinds): a function compiled on its own costs numba
    0.1-0.3 s of fixed work on a cold cache, an inlined one far less; this took a cold
    ``flexjoint paper`` from 10.8-11.3 s to 9.4 s, with bit-identical results.  (A helper with
    many call sites is cheaper compiled once: the inlined IR is retyped at every site.)

    Why a cold start pays for every *level* of compiled functions: numba gives each compiled
    function its own LLVM module with everything it calls linked in, and optimises and generates
    machine code for all of it (a cached function is self-contained).  A callee's code is therefore
    compiled again at every level above it.  The closed loop of the Panda was compiled four times
    over (the law, the overload that dispatched to it, the closed loop, the RK4 loop).  Now the law
    is called directly (controllers/registry.py::law_call), the closed loop, the plant, h0 and the
    base regressor are IR-inlined into their one caller per engine, and Python's right-hand side is
    the engine itself (simulation/engine.py::rhs_evaluator): a cold start of the Panda took 42 s
    before and 24-26 s after, back to back on one (slow) machine (docs/performance-notes.md).
    """
    if fn is None:
        return lambda f: njit(f, inline=inline, parallel=parallel, nrt=nrt, ir_inline=ir_inline)
    if inline is None:
        inline = not nrt
    old = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = CACHE_DIR
    try:
        opts = dict(cache=True, parallel=parallel, error_model="numpy")
        if ir_inline:
            opts["inline"] = "always"        # numba inlines the IR at each call site (typed there, literals kept)
        elif inline:
            opts["forceinline"] = True
        if not nrt:
            # numba's (private) switch to compile without the NRT: no reference counting on array
            # arguments, which cost about half of a right-hand side.  Only for kernels that never
            # allocate.  Should a numba release drop the switch, fall back to the ordinary compile.
            try:
                return numba.njit(_nrt=False, **opts)(fn)
            except (TypeError, KeyError):
                pass
        return numba.njit(**opts)(fn)
    finally:
        numba.config.CACHE_DIR = old


_specialised: dict = {}


def call_with_dims(fn, *args, extra: int = 0):
    """Call the compiled kernel ``fn`` from Python with its last four arguments, the robot's
    kind and dimensions (kind, n, n_par, n_mc), compiled in as constants.

    Inside compiled code the engine passes them as literal ints, and numba
    compiles each kernel for them (unrolled n-loops, constant offsets).  From
    Python, an int argument would get a second, generic compilation instead;
    this calls the specialisation for literal values (compiled, or loaded from
    the cache, on first use) through its entry point.  Without the JIT it is a
    plain call.
    """
    n = len(args)
    return call_literal(fn, args, tuple(range(n - 4 - extra, n)))


def call_kernel(fn, *args, extra: int = 0):
    """Call a right-hand-side kernel (a law's kernel, plant_kernel, closed_loop_kernel) from Python.

    Their last seven arguments are (l, S, code, kind, n, n_par, n_mc): the lane
    and the stride (0 and 1 for one run), the law's structural code (0: read
    from the packed law) and the robot's dimensions; all but l are compiled in
    as constants, as the engines pass them (see :func:`call_with_dims`).
    ``extra``: more literal arguments before kind (closed_loop_kernel's law id).
    """
    n = len(args)
    return call_literal(fn, args, tuple(range(n - 6 - extra, n)))


def call_with_kind(fn, kind, *args):
    """Call the compiled kernel ``fn(kind, *args)`` from Python with the robot kind compiled in,
    as the engine's kernels call it (the rigid-body dispatchers of models/rigid.py, through their
    compiled ``entry``)."""
    return call_literal(getattr(fn, "entry", fn), (kind, *args), (0,))


def call_literal(fn, args, literal):
    """``fn(*args)`` with the arguments at positions ``literal`` (ints) compiled in as constants."""
    if not hasattr(fn, "compile"):                   # NUMBA_DISABLE_JIT=1
        return fn(*args)
    code = fn.py_func.__code__
    missing = code.co_argcount - len(args)
    if missing > 0:                                  # trailing defaults (the stride S = 1): compile needs every type
        defaults = fn.py_func.__defaults__[-missing:]
        # an int default is compiled in, as the engine's kernels pass it (S = 1 is a literal there): one
        # compilation serves both (the rigid-body kernels that Python calls, e.g. for rest_state)
        literal = (*literal, *(len(args) + i for i, d in enumerate(defaults) if type(d) is int))
        args = (*args, *defaults)
    return literal_entry(fn, args, literal)(*args)


def literal_entry(fn, args, literal):
    """The compiled entry point of ``fn`` for the types of ``args`` (every argument), those at ``literal``
    compiled in.

    Calling it skips numba's type dispatch (microseconds for many arguments), so the
    caller must pass arguments of exactly these types (the standalone Controller checks
    them itself).  Without the JIT it is ``fn``.
    """
    if not hasattr(fn, "compile"):                   # NUMBA_DISABLE_JIT=1
        return fn
    lits = tuple(int(args[i]) for i in literal)
    key = (fn, literal, lits, *map(_type_key, args))
    entry = _specialised.get(key)
    if entry is None:
        from numba import typeof, types
        sig = tuple(types.literal(int(a)) if i in literal else typeof(a) for i, a in enumerate(args))
        entry = fn.compile(sig)
        _specialised[key] = entry
    return entry


def py(fn):
    """The plain-Python function behind compiled kernel ``fn``, for one-off calls from Python
    (layouts, initial states) that are not worth a compilation of their own."""
    return getattr(fn, "py_func", fn)


def _type_key(a):
    """What decides numba's type of an argument, cheaply (numba.typeof costs about 15 us per array)."""
    if isinstance(a, np.ndarray):
        f = a.flags
        return a.dtype.str, a.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned
    return type(a)


def is_cached(fn) -> bool:
    """Whether numba's cache (under :data:`CACHE_DIR`) holds compiled code of kernel ``fn``."""
    py = getattr(fn, "py_func", None)
    if py is None:                                   # NUMBA_DISABLE_JIT=1: nothing to compile
        return True
    mod = py.__module__.rsplit(".", 1)[-1]
    return any(Path(CACHE_DIR).rglob(f"{mod}.{py.__qualname__}-*.nbi"))


#: set in a compile helper's environment (and by a user who wants none: FLEXJOINT_COMPILE_HELPER=0)
HELPER_ENV = "FLEXJOINT_COMPILE_HELPER"


def compile_in_background(target: str, min_cores: int = 2):
    """Start a helper process that runs ``target`` ('package.module:function'), which compiles
    kernels into the shared cache, while this process goes on compiling others.

    numba compiles on one core; a cold start of the main job is compile-bound, so
    independent kernels (the metrics) compile beside the engine on a second core.
    When this process reaches them it loads them from the cache if the helper has
    finished, else compiles them itself: the result is the same either way.  The
    helper is stopped when this process exits.  Returns the Popen, or None on a
    machine with fewer than ``min_cores`` cores (the helper would only compete).
    """
    import atexit
    import subprocess
    import sys
    if (os.cpu_count() or 1) < min_cores or numba.config.DISABLE_JIT:
        return None
    if os.environ.get(HELPER_ENV):                   # a helper starts no helper of its own
        return None
    mod, func = target.split(":")
    # the helper inherits the environment, so it computes the same cache folder (CACHE_DIR)
    proc = subprocess.Popen([sys.executable, "-c", f"import {mod} as m; m.{func}()"],
                            env=dict(os.environ, **{HELPER_ENV: "1"}),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    atexit.register(lambda: proc.poll() is None and proc.kill())
    return proc
