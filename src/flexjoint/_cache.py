"""numba's on-disk cache, keyed on what each compiled function is made of.

numba's own cache keys a compiled function on its signature, its bytecode and
its file's contents, and never looks at what it calls: a caller's machine code
holds every callee it inlined or linked, so an edited callee left the caller's
cached code stale.  The package therefore used to name its whole cache by a
hash of every source file, and any edit (a docstring included) recompiled
everything.  This cache instead records, with each compiled function, the
*dependencies* its machine code was built from, and checks them when it loads:

- the top-level definitions (functions, classes) whose source lines appear in
  its typed IR: its own, and those numba inlined at the IR level
  (``inline="always"``, typed-inlined overloads);
- the dependencies of every library linked into it: the functions it calls
  (``forceinline`` ones included: LLVM inlines them after linking), the
  implementations of the overloads it uses (models/rigid.py's dispatchers,
  the registry's law lookup), each recorded the same way when it was compiled
  or loaded.

A dependency is named by its module and top-level name; its *fingerprint* is a
hash of its code objects (nested ones included, the docstring and line numbers
left out), of the values of the module-level constants they read (numba
freezes those into the machine code) and, for a compiled function, of its
decorator's options (nogil, forceinline, inline, error_model: an edit of the
decorator line alone changes no code object).  A cached entry is used only if every
fingerprint still matches: an edit recompiles exactly the functions whose code
depends on the edited definition, never more, and never serves stale code.

Each entry is one file named by a hash of (function, signature, target),
written atomically, so that processes sharing the folder (pytest-xdist
workers, compile helpers) cannot corrupt each other's entries.  A process
that misses takes a lock file for the entry; another process that misses the
same entry meanwhile waits for it rather than compiling it a second time.
"""
from __future__ import annotations

import ast
import collections
import enum
import hashlib
import importlib
import inspect
import os
import pickle
import sys
import time
import types as pytypes
import uuid
import warnings
from pathlib import Path

import numba
import numpy as np
from numba.core import compiler
from numba.core import event as _ev
from numba.core.caching import _Cache
from numba.core.errors import NumbaWarning
from numba.core.serialize import dumps

#: modules whose definitions are not tracked (their versions are part of the cache folder's name)
_UNTRACKED = ("numba", "numpy", "llvmlite", "builtins")

#: per-process counts: (event, "module.qualname") -> count; events "hit", "miss", "stale", "waited"
STATS: collections.Counter = collections.Counter()
#: per-process lists of the entry files loaded (hits) and written (compiled), in order
LOADED: list = []
SAVED: list = []

_LIB_DEPS: dict = {}            # id(library) -> (library, {dep: fingerprint}); the library kept alive
_FP: dict = {}                  # dep -> fingerprint (memo: sources do not change within a process)
_DEFS: dict = {}                # filename -> (module name, sorted [(first line, last line, top-level name)])
_HELD: dict = {}                # (id(dispatcher), key) -> lock path held by this process


# ------------------------------------------------------------------ dependencies and fingerprints

def _tracked(modname: str | None) -> bool:
    return bool(modname) and modname.split(".")[0] not in _UNTRACKED


def _module_of_file(filename: str) -> str | None:
    for name, mod in list(sys.modules.items()):
        f = getattr(mod, "__file__", None)
        if f and os.path.realpath(f) == os.path.realpath(filename):
            return name
    return None


def _defs(filename: str):
    """(module name, [(first, last, name)]) of the top-level definitions of a source file."""
    got = _DEFS.get(filename)
    if got is None:
        mod = _module_of_file(filename)
        spans = []
        try:
            tree = ast.parse(Path(filename).read_text())
        except (OSError, SyntaxError, ValueError):
            tree = None
        if tree is not None:
            for node in tree.body:
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    first = min([node.lineno] + [d.lineno for d in node.decorator_list])
                    spans.append((first, node.end_lineno, node.name))
        got = _DEFS[filename] = (mod, spans)
    return got


def _dep_of_loc(filename: str, line: int):
    """The dependency (module, top-level name) whose source holds ``filename:line``; None if untracked."""
    mod, spans = _defs(filename)
    if not _tracked(mod):
        return None
    for first, last, name in spans:
        if first <= line <= last:
            return (mod, name)
    return (mod, None)                                   # module-level code: the whole file


def _value_fp(v, h, depth=0):
    """Hash a constant as numba would freeze it; objects that are not constants by their kind only."""
    if isinstance(v, (bool, int, float, complex, str, bytes, type(None), enum.Enum, np.generic)):
        h.update(f"{type(v).__name__}:{v!r};".encode())
    elif isinstance(v, np.ndarray):
        h.update(f"nd:{v.dtype.str}:{v.shape};".encode())
        h.update(np.ascontiguousarray(v).tobytes() if v.dtype != object else b"object")
    elif isinstance(v, (tuple, list, frozenset)) and depth < 4:
        h.update(f"{type(v).__name__}(".encode())
        for x in (sorted(v, key=repr) if isinstance(v, frozenset) else v):
            _value_fp(x, h, depth + 1)
        h.update(b")")
    else:                                                # modules, functions, dispatchers, classes, objects
        t = v if isinstance(v, type) else type(v)
        h.update(f"<{getattr(t, '__module__', '?')}.{getattr(t, '__qualname__', '?')}>;".encode())


def _code_fp(code, h, names, top=True, doc=None):
    h.update(code.co_code)
    h.update(repr((code.co_argcount, code.co_posonlyargcount, code.co_kwonlyargcount, code.co_flags,
                   code.co_names, code.co_varnames, code.co_freevars, code.co_cellvars)).encode())
    names.update(code.co_names)
    for i, c in enumerate(code.co_consts):
        if isinstance(c, pytypes.CodeType):
            _code_fp(c, h, names, top=False)
        elif top and i == 0 and isinstance(c, str) and c == doc:
            continue                                     # the docstring
        else:
            _value_fp(c, h)


def _unwrap(obj):
    obj = getattr(obj, "py_func", obj)                   # a numba dispatcher
    try:
        obj = inspect.unwrap(obj)
    except ValueError:
        pass
    return getattr(obj, "py_func", obj)


def _function_fp(fn, h, seen=None):
    """Hash a function's code, defaults, closure and the module-level constants it reads.  Plain Python
    functions it refers to (the typing-time helpers of an overload, such as models/rigid.py's
    ``kind_value``) are hashed with it: what they decide is compiled in.  Compiled functions it refers to
    are not: they are dependencies of their own, recorded where they are actually compiled in."""
    seen = set() if seen is None else seen
    if fn in seen:
        return
    seen.add(fn)
    names: set = set()
    _code_fp(fn.__code__, h, names, doc=fn.__doc__)
    _value_fp(fn.__defaults__, h)
    _value_fp(fn.__kwdefaults__ and tuple(sorted(fn.__kwdefaults__.items())), h)
    g = fn.__globals__
    refs = [g[name] for name in sorted(names) if name in g]
    refs += [c.cell_contents for c in (fn.__closure__ or ()) if _has_contents(c)]
    for v in refs:
        if isinstance(v, pytypes.FunctionType) and _tracked(getattr(v, "__module__", None)):
            _function_fp(v, h, seen)
            continue
        _value_fp(v, h)
        if isinstance(v, pytypes.ModuleType) and _tracked(v.__name__):
            for attr in sorted(names):                   # constants read as module.NAME
                if attr in vars(v) and not isinstance(vars(v)[attr], (pytypes.ModuleType, type)):
                    h.update(attr.encode())
                    _value_fp(vars(v)[attr], h)


def _has_contents(cell) -> bool:
    try:
        cell.cell_contents
    except ValueError:
        return False
    return True


def fingerprint(dep) -> str | None:
    """The fingerprint of dependency ``dep`` = (module, top-level name) as the code stands; None if it is gone."""
    if dep in _FP:
        return _FP[dep]
    modname, name = dep
    fp = None
    try:
        mod = sys.modules.get(modname) or importlib.import_module(modname)
    except Exception:                                    # noqa: BLE001 (a module that no longer imports)
        mod = None
    if mod is not None:
        h = hashlib.sha256()
        if name is None:
            f = getattr(mod, "__file__", None)
            if f and os.path.exists(f):
                h.update(Path(f).read_bytes())
                fp = h.hexdigest()[:20]
        elif name in vars(mod):
            raw = vars(mod)[name]
            opts = getattr(raw, "targetoptions", None)       # a dispatcher's options are compiled in too
            if isinstance(opts, dict):                        # (nogil, forceinline, inline, error_model, _nrt)
                h.update(repr(sorted((str(k), repr(v)) for k, v in opts.items())).encode())
            obj = _unwrap(raw)
            if isinstance(obj, pytypes.FunctionType):
                _function_fp(obj, h)
                fp = h.hexdigest()[:20]
            elif isinstance(obj, type):
                for k in sorted(vars(obj)):
                    v = _unwrap(vars(obj)[k])
                    h.update(k.encode())
                    if isinstance(v, pytypes.FunctionType):
                        _function_fp(v, h)
                    else:
                        _value_fp(v, h)
                fp = h.hexdigest()[:20]
            else:
                _value_fp(obj, h)
                fp = h.hexdigest()[:20]
    _FP[dep] = fp
    return fp


def _walk_libraries(lib, out: dict, seen: set):
    for sub in getattr(lib, "_linking_libraries", ()):
        if id(sub) in seen:
            continue
        seen.add(id(sub))
        rec = _LIB_DEPS.get(id(sub))
        if rec is not None and rec[0] is sub:
            out.update(rec[1])
        else:
            _walk_libraries(sub, out, seen)


def dependencies(cres, py_func) -> dict:
    """{dep: fingerprint} of a fresh compile result: the definitions in its typed IR and in its linked libraries."""
    deps: set = set()
    own = _dep_of_loc(py_func.__code__.co_filename, py_func.__code__.co_firstlineno)
    if own is not None:
        deps.add(own)
    blocks = getattr(cres.type_annotation, "blocks", None) or {}
    seen_locs: set = set()
    for block in blocks.values():
        for stmt in block.body:
            loc = getattr(stmt, "loc", None)
            if loc is None or loc.filename is None or loc.line is None:
                continue
            key = (loc.filename, loc.line)
            if key in seen_locs:
                continue
            seen_locs.add(key)
            d = _dep_of_loc(loc.filename, loc.line)
            if d is not None:
                deps.add(d)
    out = {d: fingerprint(d) for d in deps}
    _walk_libraries(cres.library, out, set())
    return out


def _register_library(cres, deps: dict):
    _LIB_DEPS[id(cres.library)] = (cres.library, deps)


class _Recorder(_ev.Listener):
    """Records the dependencies of every compile (ours and the overload implementations numba compiles), and
    releases a lock whose compile failed."""

    def on_start(self, event):
        pass

    def on_end(self, event):
        data = event.data or {}
        disp = data.get("dispatcher")
        if disp is None:
            return
        cres = disp.overloads.get(tuple(data.get("args", ())))
        if cres is not None and getattr(cres, "library", None) is not None:
            try:
                _register_library(cres, dependencies(cres, disp.py_func))
            except Exception:                            # noqa: BLE001 (never break a compile for bookkeeping)
                pass
        if event.is_failed:
            cache = getattr(disp, "_cache", None)
            if isinstance(cache, DepCache):
                cache.release_all()


_ev.register("numba:compile", _Recorder())


# ------------------------------------------------------------------ the cache

def _sanitise(s: str) -> str:
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in s)


class DepCache(_Cache):
    """A numba cache for one function: entries checked against the fingerprints of their dependencies."""

    #: how long a process waits for another one's compile of the same entry (s) before compiling it itself
    wait_limit = 600.0

    def __init__(self, py_func, folder: str):
        self._py_func = py_func
        self._folder = folder
        self._name = f"{py_func.__module__}.{py_func.__qualname__}"
        self._base = _sanitise(self._name)
        self._enabled = True

    @property
    def cache_path(self):
        return self._folder

    def enable(self):
        self._enabled = True

    def disable(self):
        self._enabled = False

    def flush(self):
        for p in Path(self._folder).glob(f"{self._base}-*.nb[cd]"):
            p.unlink(missing_ok=True)

    # the entry of one signature on one target
    def _key(self, sig, codegen) -> tuple:
        return (self._name, repr(sig), codegen.magic_tuple(), numba.__version__, sys.version_info[:2])

    def _path(self, key) -> str:
        h = hashlib.sha256(repr(key).encode()).hexdigest()[:24]
        return os.path.join(self._folder, f"{self._base}-{h}.nbc")

    def _read(self, path, key, target_context):
        deps = entry_valid(path, key)
        if deps is None:
            if os.path.exists(path):
                STATS["stale", self._name] += 1
            return None
        try:
            with open(path, "rb") as f:
                stored_key, payload = pickle.loads(f.read())
        except FileNotFoundError:
            return None
        except Exception:                                # noqa: BLE001 (a truncated or foreign file: recompile)
            return None
        if stored_key != key:
            return None
        cres = compiler.CompileResult._rebuild(target_context, *payload)
        _register_library(cres, deps)
        STATS["hit", self._name] += 1
        LOADED.append(path)
        return cres

    def probe(self, sig, target_context) -> bool:
        """Whether a usable entry for ``sig`` is on disk (its dependencies unchanged); loads nothing."""
        key = self._key(sig, target_context.codegen())
        return entry_valid(self._path(key), key) is not None

    def load_overload(self, sig, target_context):
        if not self._enabled:
            return None
        target_context.refresh()
        key = self._key(sig, target_context.codegen())
        path = self._path(key)
        cres = self._read(path, key, target_context)
        if cres is not None:
            return cres
        # a miss: compile it here, unless another process is compiling it right now
        lock = path + ".lock"
        t0 = time.monotonic()
        waited = False
        while True:
            if self._try_lock(lock, key):
                break
            if time.monotonic() - t0 > self.wait_limit:
                break
            waited = True
            time.sleep(0.05)
            if not os.path.exists(lock):
                cres = self._read(path, key, target_context)
                if cres is not None:
                    STATS["waited", self._name] += 1
                    return cres
        if waited:
            cres = self._read(path, key, target_context)
            if cres is not None:
                self.release_all()
                STATS["waited", self._name] += 1
                return cres
        STATS["miss", self._name] += 1
        return None

    def _try_lock(self, lock, key) -> bool:
        try:
            Path(self._folder).mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(Path(lock).read_text() or "0")
            except (OSError, ValueError):
                pid = 0
            if pid == os.getpid():
                return True                              # ours (a retry within this process)
            if pid and pid_alive(pid):
                return False
            try:                                         # its owner died (or has not written its pid yet)
                if pid or time.time() - os.path.getmtime(lock) > 5.0:
                    os.unlink(lock)
            except OSError:
                pass
            return False
        except OSError:
            return True                                  # an unwritable folder: compile without a lock
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        _HELD[(id(self), key)] = lock
        return True

    def release_all(self):
        for k in [k for k in _HELD if k[0] == id(self)]:
            try:
                os.unlink(_HELD.pop(k))
            except OSError:
                pass

    def save_overload(self, sig, data):
        try:
            if not self._enabled or not self._cachable(data):
                return
            key = self._key(sig, data.codegen)
            deps = _LIB_DEPS.get(id(data.library), (None, None))[1]
            if deps is None:
                deps = dependencies(data, self._py_func)
                _register_library(data, deps)
            if any(fp is None for fp in deps.values()):
                return                                   # built from something we cannot fingerprint: not cached
            path = self._path(key)
            # the payload first, then the small record of its dependencies that makes it valid
            if _write(path, dumps((key, data._reduce()))) and _write(path[:-1] + "d", pickle.dumps((key, deps))):
                SAVED.append(path)
        finally:
            self.release_all()

    def _cachable(self, cres) -> bool:
        why = None
        if any(not x.can_cache for x in cres.lifted):
            why = "it uses lifted code"
        elif cres.library.has_dynamic_globals:
            why = "it uses dynamic globals (such as ctypes pointers and large global arrays)"
        if why:
            warnings.warn(f"cannot cache compiled function {self._name}: {why}", NumbaWarning)
            return False
        return True


def _write(path: str, blob: bytes) -> bool:
    """Write ``blob`` to ``path`` atomically (a temporary file, then a rename)."""
    tmp = f"{path}.tmp.{uuid.uuid4().hex[:12]}"
    try:
        with open(tmp, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)
        return True
    except OSError:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        return False


def entry_valid(path: str, key=None) -> dict | None:
    """The dependencies of the entry at ``path`` (``X.nbc``, its record ``X.nbd``) if every fingerprint still
    matches (and its key is ``key``, when given); None otherwise."""
    try:
        with open(path[:-1] + "d", "rb") as f:
            stored_key, deps = pickle.loads(f.read())
    except Exception:                                    # noqa: BLE001 (missing, truncated or foreign)
        return None
    if key is not None and stored_key != key:
        return None
    if not os.path.exists(path):
        return None
    for dep, fp in deps.items():
        if fingerprint(dep) != fp:
            return None
    return deps


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this machine (one we may not signal counts as running)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def attach(dispatcher, folder: str):
    """Give a numba dispatcher this cache (in place of numba's own) in ``folder``."""
    dispatcher._cache = DepCache(dispatcher.py_func, folder)
    return dispatcher


def cached_entries(py_func, folder: str) -> list:
    """The entry files of ``py_func`` in ``folder`` (any signature)."""
    return sorted(Path(folder).glob(f"{_sanitise(py_func.__module__ + '.' + py_func.__qualname__)}-*.nbc"))
