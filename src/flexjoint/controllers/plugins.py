"""Plug-ins: control laws from outside the package, registered with no edit of it (docs/extending.md, 'Plug-ins').

A plug-in is a module that registers one or more laws when it is imported
(``registry.register(Law(...))``, as the packaged laws do).  Three ways name it:

- an entry point of an installed package, group ``flexjoint.controllers``
  (pyproject.toml: ``[project.entry-points."flexjoint.controllers"] motor-pd = "my_pkg.motor_pd"``);
  the value is a module, or a ``Law`` in one (``"my_pkg.motor_pd:LAW"``), which is registered if it is not yet;
- ``--plugin MODULE`` on a command (a module name, or the path of a .py file);
- $FLEXJOINT_PLUGINS: module names or .py paths separated by commas (or os.pathsep).

The registry imports the entry points and $FLEXJOINT_PLUGINS on the first question that may need them
(registry.names, registry.get, a lookup by id that misses), so every command, the Python API and every
process a command starts (sweep and compare workers, the conformance checker's NUMBA_DISABLE_JIT run:
the CLI puts its --plugin modules into $FLEXJOINT_PLUGINS) know the same laws.  A plug-in that cannot be
imported, that registers no law or a law that breaks the contract's form (:func:`check_law`) is refused
with one line naming it and the reason (:class:`PluginError`, a ValueError: the CLI's exit 2), and the
laws it registered are taken out again.
"""
from __future__ import annotations

import importlib
import importlib.util
import inspect
import math
import os
import sys
import traceback
from pathlib import Path

from .._jit import py
from . import registry

GROUP = "flexjoint.controllers"
ENV = "FLEXJOINT_PLUGINS"
KERNEL_ARGS = ("lp", "xc", "xco", "dxc", "dxo", "sig", "so", "w", "l", "S_", "code_", "kind_", "n_", "n_par_",
               "n_mc_")

#: plug-ins imported in this process: target -> the names of the laws it registered
LOADED: dict[str, tuple] = {}


class PluginError(ValueError):
    """A plug-in that could not be used: one line naming it and why."""


def env_plugins() -> list[str]:
    """The plug-ins named by $FLEXJOINT_PLUGINS (commas or os.pathsep between them)."""
    raw = os.environ.get(ENV, "").replace(os.pathsep, ",")
    return [t.strip() for t in raw.split(",") if t.strip()]


def add_to_env(targets) -> None:
    """Name ``targets`` in $FLEXJOINT_PLUGINS too, so that the processes this one starts import them."""
    have = env_plugins()
    new = [t for t in targets if t not in have]
    if new:
        os.environ[ENV] = ",".join(have + [_absolute(t) for t in new])


def _absolute(target: str) -> str:
    p = Path(target)
    return str(p.resolve()) if target.endswith(".py") and p.is_file() else target


def load_plugins(modules=(), env: bool = True, entry_points: bool = True) -> list[str]:
    """Import the plug-ins named by ``modules``, by $FLEXJOINT_PLUGINS (``env``) and by the installed packages'
    entry points (``entry_points``), each once per process; the names of the laws they registered."""
    out: list[str] = []
    if env and entry_points:
        registry._PLUGINS["loaded"] = True            # the registry's own first load is this one
    for t in modules:
        out += load_plugin(t, "--plugin")
    if env:
        for t in env_plugins():
            out += load_plugin(t, f"${ENV}")
    if entry_points:
        for ep in _entry_points():
            out += _load_entry_point(ep)
    return out


def _entry_points():
    from importlib.metadata import entry_points
    try:
        return list(entry_points(group=GROUP))
    except Exception:                      # a broken installation's metadata: no plug-ins from it
        return []


def load_plugin(target: str, origin: str = "--plugin") -> list[str]:
    """Import the plug-in ``target`` (a module name or a .py path); the names of the laws it registered."""
    target = str(target).strip()
    if target in LOADED:
        return list(LOADED[target])
    label = f"plugin {target!r}" + (f" (from {origin})" if origin != "--plugin" else "")
    if not target:
        raise PluginError(f"{label}: empty name; give a module name (my_pkg.my_law) or a .py file")
    before = dict(registry._BY_NAME)
    try:
        module = _import(target)
    except (PluginError, KeyboardInterrupt):
        _undo(before)
        raise
    except BaseException as exc:                                  # noqa: BLE001 (SystemExit of a broken module too)
        _undo(before)
        raise PluginError(f"{label}: {_why(exc)}") from None
    new = [k for k in registry._BY_NAME if k not in before]
    laws = new or [law.name for law in registry._BY_NAME.values() if _module_of(law) == module.__name__]
    _accept(label, laws, new, before)
    LOADED[target] = tuple(laws)
    return laws


def _load_entry_point(ep) -> list[str]:
    key = f"{ep.name} = {ep.value}"
    if key in LOADED:
        return list(LOADED[key])
    dist = getattr(getattr(ep, "dist", None), "name", None)
    label = f"plugin {ep.value!r} (entry point {ep.name!r} of {dist or 'an installed package'})"
    before = dict(registry._BY_NAME)
    try:
        obj = ep.load()
        if isinstance(obj, registry.Law) and obj.name not in registry._BY_NAME:
            registry.register(obj)
    except KeyboardInterrupt:                                     # Ctrl-C while importing: the CLI's one line
        _undo(before)
        raise
    except BaseException as exc:                                  # noqa: BLE001
        _undo(before)
        raise PluginError(f"{label}: {_why(exc)}") from None
    new = [k for k in registry._BY_NAME if k not in before]
    mod = ep.value.split(":", 1)[0].strip()
    laws = new or [law.name for law in registry._BY_NAME.values() if _module_of(law) == mod]
    if isinstance(obj, registry.Law):
        laws = laws or [obj.name]
    _accept(label, laws, new, before)
    LOADED[key] = tuple(laws)
    return laws


def _import(target: str):
    if target.endswith(".py"):
        p = Path(target)
        if not p.is_file():
            raise PluginError(f"plugin {target!r}: no such file; give a module name (my_pkg.my_law) or a .py file")
        folder = str(p.resolve().parent)
        if folder not in sys.path:
            sys.path.insert(0, folder)            # importable by name: pickled specs find it in other processes
        return importlib.import_module(p.stem)
    if importlib.util.find_spec(target.split(".")[0]) is None:
        raise PluginError(f"plugin {target!r}: no module named {target.split('.')[0]!r} on the Python path "
                          "(install its package, or set PYTHONPATH, or give the .py file)")
    return importlib.import_module(target)


def _why(exc) -> str:
    """Why a plug-in failed, in one line: a law the registry refused, or the import's exception."""
    frames = traceback.extract_tb(exc.__traceback__)
    msg = (str(exc).strip().splitlines() or [""])[0]
    if isinstance(exc, ValueError) and any(f.name == "register" and f.filename.endswith("registry.py")
                                           for f in frames):
        return f"registers a bad law: {msg}"
    where = next((f for f in reversed(frames) if "importlib" not in f.filename), None)
    at = f" at {Path(where.filename).name}:{where.lineno}" if where is not None else ""
    return f"cannot import it ({type(exc).__name__}{': ' + msg if msg else ''}{at})"


def _undo(before: dict) -> None:
    for k in [k for k in registry._BY_NAME if k not in before]:
        registry.unregister(k)


def _accept(label, laws, new, before) -> None:
    if not laws:
        raise PluginError(f"{label}: registers no control law (a plug-in module calls "
                          "registry.register(Law(...)) when it is imported; docs/extending.md, 'Plug-ins')")
    for name in new:
        problem = check_law(registry._BY_NAME[name])
        if problem:
            _undo(before)
            raise PluginError(f"{label}: registers a bad law: controller {name!r}: {problem}")


def _module_of(law) -> str:
    return getattr(py(law.kernel), "__module__", "") or getattr(law.spec, "__module__", "")


def check_law(law) -> str:
    """The first way ``law`` breaks the form of the contract (docs/extending.md), or "" (what can be checked
    without running it; flexjoint conform checks what it computes)."""
    if not isinstance(law.spec, type) or not callable(getattr(law.spec, "kernel", None)):
        return f"spec: must be the parameter dataclass, with a kernel(plant) method; got {law.spec!r}"
    k = law.kernel
    if not callable(k):
        return f"kernel: must be a function compiled with flexjoint._jit.njit(nrt=False), got {k!r}"
    try:
        args = tuple(inspect.signature(py(k)).parameters)
    except (TypeError, ValueError):
        return "kernel: has no readable signature"
    if len(args) != len(KERNEL_ARGS):
        return (f"kernel: takes the {len(KERNEL_ARGS)} arguments ({', '.join(KERNEL_ARGS)}), got {len(args)} "
                f"({', '.join(args)})")
    for label, fn, dims in (("state_size", law.state_size, (2, 5)), ("packed_size", law.packed_size, (2, 5, 1))):
        if not callable(fn):
            return f"{label}: must be a register_jitable function of {dims}, got {fn!r}"
        try:
            v = fn(*dims)
        except Exception as exc:                                 # noqa: BLE001
            return f"{label}{dims}: raised {type(exc).__name__}: {exc}"
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            return f"{label}{dims}: must be an int >= 0, got {v!r}"
    sig = law.signals
    if not isinstance(sig, tuple) or not all(isinstance(s, str) and s.isidentifier() for s in sig):
        return f"signals: must be a tuple of names (identifiers), got {sig!r}"
    if len(set(sig)) != len(sig):
        return f"signals: a name is given twice in {sig!r}"
    if not callable(law.initial_state) or len(inspect.signature(law.initial_state).parameters) != 4:
        return "initial_state: must be a function (lp, xc, w, wl)"
    if law.state_blocks:
        for n, npar in ((2, 5), (7, 43)):
            try:
                total = sum(int(size(n, npar)) for _, size in law.state_blocks)
            except Exception as exc:                             # noqa: BLE001
                return f"state_blocks: a size raised {type(exc).__name__}: {exc}"
            if total != law.state_size(n, npar):
                return (f"state_blocks: sizes add up to {total} at n = {n}, n_par = {npar}, but state_size is "
                        f"{law.state_size(n, npar)}")
    for label in ("filter_rates", "code", "freeze", "conditions", "on_grid", "design", "start_torque"):
        v = getattr(law, label)
        if v is not None and not callable(v):
            return f"{label}: must be a function or None, got {v!r}"
    lim = law.sample_limit
    if lim is not None and (isinstance(lim, bool) or not isinstance(lim, (int, float))
                            or not math.isfinite(lim) or lim <= 0):
        return f"sample_limit: must be a positive number (omega_f,max Ts) or None, got {lim!r}"
    ref = law.reference
    if ref is not None and not (isinstance(ref, registry.Reference) and callable(ref.derivative)
                                and callable(ref.initial_state)):
        return f"reference: must be a registry.Reference(derivative, initial_state), got {ref!r}"
    return ""
