"""The controller registry: every control law registers here, and every engine, tool and command takes it from here.

A law is one module (docs/extending.md): a frozen parameter dataclass, a compiled
kernel, its state size and signal names, and a Python initial state.  It is
registered by name::

    register(Law(name="my-law", title="My law", spec=MyLaw, kernel=my_kernel, state_size=my_state_size,
                 packed_size=my_packed_size, signals=("e", "u_pd"), initial_state=my_initial_state))

and from then on ``simulate``, the batch lanes, the sampled engine, the standalone
``Controller``, scenarios (``controller.kind = "my-law"``), sweeps, the stability tools
and the CLI know it.  Compiled code reaches the law through :func:`law_call` and the
other ``law_*`` functions below, whose first argument is the law's id as a literal
int: numba resolves the call at compile time, so a run compiles only the law it uses.

The id is a hash of the law's name (stable across edits: numba's cache checks what each
compiled function was built from, flexjoint/_cache.py); ``version`` hashes the law's module
source, for results that must be recomputed when the law changes (``flexjoint compare``).

A law from outside the package (a plug-in: an installed package's entry point in the group
``flexjoint.controllers``, a module named by ``--plugin`` or by $FLEXJOINT_PLUGINS) registers
itself the same way when its module is imported; controllers/plugins.py imports them, on the
first question to this registry that may need them (:func:`names`, :func:`get`, a lookup
that misses), so that the Python API and every command know them (docs/extending.md,
'Plug-ins').  ``Law.reference`` is the law's equations in plain numpy: the oracle of the
conformance checker (flexjoint/conformance).
"""
from __future__ import annotations

import inspect
import zlib
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numba import types
from numba.core.errors import TypingError
from numba.extending import overload

from .._jit import njit


@dataclass(frozen=True)
class Reference:
    """A law's own equations in plain numpy, separate from its kernel: the oracle of the conformance checker
    (flexjoint/conformance, docs/extending.md, 'Its reference').

    ``derivative(spec, plant, xc, x, model) -> (u, dxc, signals)`` and ``initial_state(spec, plant, x, model)
    -> xc``: ``spec`` the law's parameters, ``plant`` the nominal plant it is packed for, ``xc`` the controller
    state, ``x`` the measurement and the reference (conformance.Point: q, theta, qdot, thetadot (None for an
    output-feedback law), q_d, dq_d, ddq_d), ``model`` the rigid model in numpy (conformance.RigidReference:
    M, C, Cv, G, Y, inverse_dynamics, jet at any parameter vector).  ``signals``: {name: n values}.
    ``variants``: keyword sets of the spec that the checker runs besides the defaults (the law's options).
    ``rtol``: how closely the kernel must agree (relative); 1e-10 unless the kernel itself is not exact to
    rounding (the baselines' numerical jet on n-DOF trees, controllers/_baseline.py: 1e-9).
    """

    derivative: Callable
    initial_state: Callable
    variants: tuple = ()
    rtol: float = 1e-10


@dataclass(frozen=True)
class Law:
    """One registered control law (the contract of docs/extending.md)."""

    name: str                     # registry key, as a scenario writes it: controller.kind = "ra-oftc"
    title: str                    # display name, e.g. "RA-OFTC"
    spec: type                    # the frozen parameter dataclass: spec(**gains).kernel(plant) packs the law
    kernel: object                # njit(nrt=False) kernel(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_,
                                  #   kind_, n_, n_par_, n_mc_): u -> w[wl.u:], d xc/dt -> dxc, signals -> sig
    state_size: Callable          # register_jitable (n, n_par) -> entries of the controller state
    packed_size: Callable         # register_jitable (n, n_par, n_mc) -> entries of the packed parameters
    signals: tuple                # names of the signals, n entries each, in the order the kernel writes them
    initial_state: Callable       # (lp, xc, w, wl): controller state from the first measurement in w (Python)
    full_state: bool = False      # reads q', theta' (else they are NaN for it)
    state_blocks: tuple = ()      # ((name, size(n, n_par)), ...) naming the controller state, in order
    filter_rates: Callable | None = None   # (lp) -> rate A (1/s) of each state for the discretisations, 0: none
    code: Callable | None = None  # (lp) -> int: the law's own structural switches (bits from 256 up), or None
    writes_trig: bool = False     # the kernel writes the measured q's trig block (rigid_trig into w[wl.tl:]);
                                  # the closed loop's plant then reads it instead of computing it again
    freeze: Callable | None = None    # (spec) -> spec with its adaptation held constant (Floquet test), or None
    conditions: Callable | None = None  # (plant, spec, q0) -> [stability.conditions.Condition], or None
    tuning_space: dict = field(default_factory=dict)   # scenario key -> (low, high): what `flexjoint tune` searches
    listed: bool = True           # in names(): offered by scenarios, sweeps, compare, tune and the CLI; False for an
                                  # input that is not a feedback law (controllers/open_loop.py), reached by get()
    on_grid: Callable | None = None   # (spec, stage times, sampled) -> spec for one run of simulate(): a law whose
                                      # parameters depend on the run's time grid (a tabulated u(t)), or None
    reference: Reference | None = None   # the law's equations in plain numpy (the conformance checker's oracle)
    design: Callable | None = None    # (spec, controllers.design.DesignPoint) -> {field: value}: the design rule that
                                      # sets every gain left None from the arm it is given (docs/controllers.md)
    start_torque: Callable | None = None  # (resolved spec, DesignPoint) -> per-joint torque (Nm) the law answers the
                                          # start error with, for the rule's effort check; None: the slow loop's
                                          # |(M + J)(omega_s^2 e(0) + 2 omega_s e'(0))| of (DR6)
    sample_limit: float | None = None     # the largest omega_f,max / control_rate (omega_f of (DR1), rad/s, against
                                          # Hz) at which the law's design rule was measured to hold in a sampled
                                          # loop; beyond it the rule refuses, in one line (None: not checked)
    description: str = ""
    references: str = ""
    id: int = field(default=0)
    version: str = field(default="")   # a hash of the law's module source (set by register)

    def state_names(self, n: int, n_par: int) -> list[str]:
        """Names of the controller state's entries (P_hat[1], ...: counted from 1)."""
        out = []
        for name, size in self.state_blocks:
            out += [f"{name}[{i + 1}]" for i in range(size(n, n_par))]      # counted from 1, as the joints
        if len(out) != self.state_size(n, n_par):
            out = [f"xc[{i + 1}]" for i in range(self.state_size(n, n_par))]
        return out

    def rates(self, lp) -> np.ndarray:
        """Per-state linear rates for the sampled-data rules (controllers/discrete.py); zeros if none."""
        n, n_par = int(lp[3]), int(lp[4])
        if self.filter_rates is None:
            return np.zeros(self.state_size(n, n_par))
        return np.ascontiguousarray(self.filter_rates(lp), dtype=float)


_BY_NAME: dict[str, Law] = {}
_BY_ID: dict[int, Law] = {}


def _law_id(law: Law) -> int:
    return (zlib.crc32(law.name.encode()) & 0x3FFFFFFF) | 0x1000   # < 2^30: exact in a float


def _law_version(law: Law) -> str:
    mod = inspect.getmodule(law.kernel.py_func if hasattr(law.kernel, "py_func") else law.kernel)
    try:
        src = inspect.getsource(mod) if mod is not None else ""
    except (OSError, TypeError):
        src = ""
    return f"{zlib.crc32(src.encode()):08x}"


def register(law: Law) -> Law:
    """Register ``law`` under its name (a name registered twice is refused)."""
    if not law.name or law.name != law.name.strip().lower():
        raise ValueError(f"controller name: must be lower case without spaces, got {law.name!r}")
    if law.name in _BY_NAME:
        raise ValueError(f"controller {law.name!r}: already registered")
    object.__setattr__(law, "id", _law_id(law))
    object.__setattr__(law, "version", _law_version(law))
    if law.id in _BY_ID:
        raise ValueError(f"controller {law.name!r}: id clash with {_BY_ID[law.id].name!r}; rename it")
    _BY_NAME[law.name] = law
    _BY_ID[law.id] = law
    return law


def unregister(name: str) -> None:
    """Take the law registered as ``name`` out of the registry (a test's own law; a plug-in that failed its
    checks, controllers/plugins.py).  Compiled engines that ran it keep their code."""
    law = _BY_NAME.pop(name, None)
    if law is not None:
        _BY_ID.pop(law.id, None)


_PLUGINS = {"loaded": False}


def _plugins() -> None:
    """Import the plug-ins (entry points, $FLEXJOINT_PLUGINS) once, on the first question that may need them."""
    if not _PLUGINS["loaded"]:
        _PLUGINS["loaded"] = True
        from .plugins import load_plugins
        load_plugins()


def names() -> list[str]:
    """The registered controllers' names, in registration order (the listed ones: not the open-loop input)."""
    _plugins()
    return [k for k, law in _BY_NAME.items() if law.listed]


def get(name: str) -> Law:
    """The law registered as ``name``; one-line ValueError naming the choices otherwise."""
    key = str(name).strip().lower()
    if key not in _BY_NAME:
        _plugins()
    if key not in _BY_NAME:
        raise ValueError(f"controller: unknown controller {name!r}; choose one of {', '.join(names())} (a law of "
                         "your own: --plugin MODULE, docs/extending.md, 'Plug-ins')")
    return _BY_NAME[key]


def by_id(law_id) -> Law:
    if int(law_id) not in _BY_ID:
        _plugins()
    return _BY_ID[int(law_id)]


def law_id(name: str) -> int:
    """The registry id of the law registered as ``name`` (exactly as registered; packing calls this per run)."""
    try:
        return _BY_NAME[name].id
    except KeyError:
        return get(name).id


def law_of(lp) -> Law:
    """The law of a packed parameter array (its id is lp[0])."""
    try:
        return _BY_ID[int(lp[0])]
    except KeyError:
        return by_id(lp[0])


def law_of_spec(spec) -> Law:
    """The law whose parameter dataclass ``spec`` is an instance of."""
    for law in _BY_NAME.values():
        if type(spec) is law.spec:
            return law
    raise ValueError(f"controller: {type(spec).__name__} is not a registered controller's parameters")


# ---- compiled dispatch: the first argument is the law's id, a literal int

def _literal(law_):
    if isinstance(law_, types.IntegerLiteral):
        return _BY_ID[law_.literal_value]
    raise TypingError("the law id must be a literal int (pass it through _jit.call_with_law)")


def law_kernel(law_):
    """The compiled kernel of the law with registry id ``law_``.  In compiled code law_ is a literal int and
    the lookup is resolved when the caller compiles: the value is the kernel itself, called directly."""
    return _BY_ID[int(law_)].kernel


@njit(nrt=False, ir_inline=True)
def law_call(law_, lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_):
    """The law's kernel.  Compiled, the call goes straight to the kernel of law_ (a literal int): no function
    of its own is compiled in between (an overload's implementation would be one, and each compiled function
    generates machine code for everything it calls: for the Panda that cost 3.5 s of a cold start)."""
    law_kernel(law_)(lp, xc, xco, dxc, dxo, sig, so, w, l, S_, code_, kind_, n_, n_par_, n_mc_)


def law_state_size(law_, n, n_par):
    return _BY_ID[int(law_)].state_size(n, n_par)


def law_packed_size(law_, n, n_par, n_mc):
    return _BY_ID[int(law_)].packed_size(n, n_par, n_mc)


def law_n_signals(law_):
    return len(_BY_ID[int(law_)].signals)


def law_writes_trig(law_):
    return _BY_ID[int(law_)].writes_trig


@overload(law_kernel, prefer_literal=True)
def _ov_kernel(law_):
    k = _literal(law_).kernel

    def impl(law_):
        return k                 # the kernel as a value (numba's Dispatcher type): its call compiles as a direct one
    return impl


@overload(law_state_size, prefer_literal=True, inline="always")
def _ov_state_size(law_, n, n_par):
    f = _literal(law_).state_size

    def impl(law_, n, n_par):
        return f(n, n_par)
    return impl


@overload(law_packed_size, prefer_literal=True, inline="always")
def _ov_packed_size(law_, n, n_par, n_mc):
    f = _literal(law_).packed_size

    def impl(law_, n, n_par, n_mc):
        return f(n, n_par, n_mc)
    return impl


@overload(law_n_signals, prefer_literal=True, inline="always")
def _ov_n_signals(law_):
    m = len(_literal(law_).signals)

    def impl(law_):
        return m
    return impl


@overload(law_writes_trig, prefer_literal=True, inline="always")
def _ov_writes_trig(law_):
    b = bool(_literal(law_).writes_trig)

    def impl(law_):
        return b
    return impl
