"""The package's one JIT decorator: numba.njit with a cache that follows what each function is made of.

The cache (flexjoint/_cache.py) records with each compiled function the
definitions its machine code was built from (its own, those inlined into it,
those of every function and overload implementation linked into it) and
their fingerprints, and serves the entry only while all of them are
unchanged: an edit recompiles exactly what depends on it.  The folder is
$NUMBA_CACHE_DIR/kernels when that is set, else $XDG_CACHE_HOME (or
~/.cache) /flexjoint/kernels.  ``NUMBA_DISABLE_JIT=1`` runs the same
functions as plain Python.
"""
from __future__ import annotations

import os
from pathlib import Path

import numba
import numpy as np

from . import _cache
from . import _numba_flags  # noqa: F401  (numba's flag comparisons, faster and the same: compile time)
from ._kinds import TWO_LINK


def cache_dir() -> Path:
    """Where the compiled kernels are cached (one file per function, signature and target)."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "flexjoint")
    return Path(base) / "kernels"


CACHE_DIR = str(cache_dir())

#: every dispatcher made by :func:`njit`, by "module.qualname" (for the cache report)
DISPATCHERS: dict = {}


def njit(fn=None, *, inline: bool | None = None, parallel: bool = False, nrt: bool = True, ir_inline: bool = False,
         nogil: bool = False):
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
        return lambda f: njit(f, inline=inline, parallel=parallel, nrt=nrt, ir_inline=ir_inline, nogil=nogil)
    if inline is None:
        inline = not nrt
    opts = dict(parallel=parallel, error_model="numpy")
    if nogil:
        opts["nogil"] = True             # releases the GIL: Python threads run it side by side (the batch)
    if ir_inline:
        opts["inline"] = "always"        # numba inlines the IR at each call site (typed there, literals kept)
    elif inline:
        opts["forceinline"] = True
    disp = None
    if not nrt:
        # numba's (private) switch to compile without the NRT: no reference counting on array
        # arguments, which cost about half of a right-hand side.  Only for kernels that never
        # allocate.  Should a numba release drop the switch, fall back to the ordinary compile.
        try:
            disp = numba.njit(_nrt=False, **opts)(fn)
        except (TypeError, KeyError):
            disp = None
    if disp is None:
        disp = numba.njit(**opts)(fn)
    if hasattr(disp, "py_func"):                         # not under NUMBA_DISABLE_JIT=1
        _cache.attach(disp, CACHE_DIR)
        DISPATCHERS[f"{fn.__module__}.{fn.__qualname__}"] = disp
        if opts.get("forceinline"):
            _inline_only_literal_n(disp)
    return disp


#: the parameter names that carry a robot's joint count
_N_NAMES = ("n_",)


def _inline_only_literal_n(disp):
    """Compile ``disp`` always-inline only where its joint count is a literal.

    With n literal (the two-link arm, specialised robots) the kernels' loops unroll and inlining the
    whole right-hand side into one function is what makes it fast.  With n read at run time (every
    other n-DOF robot) an always-inline kernel is copied into every call site, and LLVM's loop passes
    over the copies of its loops cost far more than the calls save: the sampled-data engine of the
    3-link arm took 95 s of CPU to compile that way, against 21 s with n literal (docs/performance-notes.md).
    So a kernel whose n is not literal is compiled as a function of its own and called.
    """
    import inspect
    from numba.core import types
    try:
        params = list(inspect.signature(disp.py_func).parameters)
    except (TypeError, ValueError):
        return
    where = [i for i, p in enumerate(params) if p in _N_NAMES]
    if not where:
        return
    comp = disp._compiler
    core = comp._compile_core

    def compile_core(args, return_type):
        generic = any(i < len(args) and isinstance(args[i], types.Integer)
                      and not isinstance(args[i], types.Literal) for i in where)
        if not generic:
            return core(args, return_type)
        comp.targetoptions["forceinline"] = False
        try:
            return core(args, return_type)
        finally:
            comp.targetoptions["forceinline"] = True
    comp._compile_core = compile_core


def cache_report() -> dict:
    """This process's cache events: {"hits": n, "misses": n, "stale": n, "waited": n, "compiled": [names]}.

    A miss is a compilation (nothing usable on disk); "stale" counts entries
    refused because a definition they were built from has changed since;
    "waited": entries another process was compiling, loaded when it finished.
    """
    st = _cache.STATS
    out = {"hits": sum(v for (e, _), v in st.items() if e == "hit")}
    out["misses"] = sum(v for (e, _), v in st.items() if e == "miss")
    out["stale"] = sum(v for (e, _), v in st.items() if e == "stale")
    out["waited"] = sum(v for (e, _), v in st.items() if e == "waited")
    out["compiled"] = sorted({name for (e, name), v in st.items() if e == "miss"})
    out["stale_names"] = sorted({name for (e, name), v in st.items() if e == "stale"})
    out["loaded"] = list(_cache.LOADED)
    out["saved"] = list(_cache.SAVED)
    return out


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

    The robot's dimensions: every kernel takes (kind, n, n_par, n_mc) as its last four
    arguments.  For the two-link arm all four are compiled in.  For an n-DOF robot only
    the kind is, and n, n_par, n_mc are read at run time, so that one compilation of each
    engine serves every robot (:func:`specialised` says when a robot's own literal-n
    compilation is used instead).
    """
    if not hasattr(fn, "compile"):                   # NUMBA_DISABLE_JIT=1
        return fn
    literal = _dims_policy(fn, args, tuple(literal))
    lits = tuple(int(args[i]) for i in literal)
    key = (fn, literal, lits, *map(_type_key, args))
    entry = _specialised.get(key)
    if entry is None:
        from numba import typeof, types
        sig = tuple(types.literal(int(a)) if i in literal else typeof(a) for i, a in enumerate(args))
        entry = fn.compile(sig)
        _specialised[key] = entry
    return entry


#: robots (kind, n, n_par, n_mc) whose engines are compiled with n literal, or n read at run time even where a
#: literal-n compilation is cached (:func:`specialise`)
LITERAL_N_ROBOTS: set = set()
GENERIC_N_ROBOTS: set = set()
#: FLEXJOINT_LITERAL_N=1: every n-DOF robot's engines compiled for its literal n
_LITERAL_N_ALL = os.environ.get("FLEXJOINT_LITERAL_N", "") not in ("", "0")


def specialise(kind: int, n: int, n_par: int, n_mc: int, on: bool | None = True) -> None:
    """Choose how the engines of the n-DOF robot with these dimensions are compiled.

    ``on=True``: for its literal n (constant trip counts and offsets, unrolled loops: docs/performance.md
    measures the gain), at the price of a compilation per robot and engine.  ``on=False``: the engines
    compiled once for every n (n read at run time), even where a literal-n compilation is cached.
    ``on=None`` (the default state): the shared engines, or the robot's own literal-n compilation where the
    cache already holds it (the results are the same, bit for bit).
    """
    key = (int(kind), int(n), int(n_par), int(n_mc))
    LITERAL_N_ROBOTS.discard(key)
    GENERIC_N_ROBOTS.discard(key)
    if on is True:
        LITERAL_N_ROBOTS.add(key)
    elif on is False:
        GENERIC_N_ROBOTS.add(key)
    _POLICY.clear()


def _dims_policy(fn, args, literal):
    """The literal positions of a call after the dimension rule of :func:`literal_entry`."""
    m = len(args)
    last = tuple(range(m - 4, m))
    if m < 4 or not set(last) <= set(literal):
        return literal
    dims = tuple(int(args[i]) for i in last)
    if dims[0] == TWO_LINK or dims in LITERAL_N_ROBOTS or _LITERAL_N_ALL:
        return literal
    generic = tuple(i for i in literal if i not in last[1:])
    if dims in GENERIC_N_ROBOTS:
        return generic
    memo = (fn, literal, dims, *map(_type_key, args))
    got = _POLICY.get(memo)
    if got is None:
        got = _POLICY[memo] = literal if _literal_cached(fn, args, literal) else generic
    return got


_POLICY: dict = {}


def _literal_cached(fn, args, literal) -> bool:
    """Whether the cache holds a usable compilation of ``fn`` for these literals (not compiling anything)."""
    from numba import typeof, types
    sig = tuple(types.literal(int(a)) if i in literal else typeof(a) for i, a in enumerate(args))
    key = (fn, literal, tuple(int(args[i]) for i in literal), *map(_type_key, args))
    if key in _specialised:
        return True
    cache = getattr(fn, "_cache", None)
    return isinstance(cache, _cache.DepCache) and cache.probe(sig, fn.targetctx)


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
    return bool(_cache.cached_entries(py, CACHE_DIR))


#: set in a compile helper's environment (and by a user who wants none: FLEXJOINT_COMPILE_HELPER=0)
HELPER_ENV = "FLEXJOINT_COMPILE_HELPER"


#: the helpers this process started (compile_in_background), to tell whether one is still at work
_STARTED: list = []


def helper_running() -> bool:
    """Whether a helper that this process started is still compiling (a second would only compete)."""
    return any(p.poll() is None for p in _STARTED)


def compile_in_background(target: str, min_cores: int = 2, payload=None):
    """Start a helper process that runs ``target`` ('package.module:function'), which compiles
    kernels into the shared cache, while this process goes on compiling others.  ``payload``: a
    JSON-able value passed to it (``function(payload)``; through a temporary file that the helper
    removes once read).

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
    code, path = f"import {mod} as m; m.{func}()", None
    if payload is not None:
        import json
        import tempfile
        fd, path = tempfile.mkstemp(prefix="flexjoint-helper-", suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump(payload, f)
        code = (f"import json, os, {mod} as m\nwith open({path!r}) as f:\n    d = json.load(f)\n"
                f"os.unlink({path!r})\nm.{func}(d)")
    # the helper inherits the environment, so it computes the same cache folder (CACHE_DIR)
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ, **{HELPER_ENV: "1"}),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _STARTED.append(proc)

    def stop():
        if proc.poll() is None:
            proc.kill()
        if path is not None and os.path.exists(path):        # killed before it read its payload
            os.unlink(path)
    atexit.register(stop)
    return proc
