"""The compile cache follows what each function is made of (flexjoint/_cache.py): an edit recompiles exactly what
depends on it, never serves stale machine code, and leaves the rest loaded from disk."""
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import flexjoint
from flexjoint import _cache
from flexjoint._jit import njit

PKG = Path(flexjoint.__file__).resolve().parent

# one short run of each named law on the paper arm, in a fresh process; prints the cache report and u(T)
_RUN = textwrap.dedent("""
    import json, sys
    import numpy as np
    from flexjoint import FlexibleJointPlant, two_link, simulate, section6_reference, section6_disturbance
    from flexjoint.controllers import registry
    from flexjoint._jit import cache_report
    out = {}
    for name in sys.argv[1].split(","):
        before = cache_report()
        plant = FlexibleJointPlant(two_link(), K=1e4)
        r = simulate(plant, registry.get(name).spec(), section6_reference(), section6_disturbance(), T=0.02,
                     dt=1e-4)
        rep = cache_report()
        out[name] = {"u": r.u[-1].tolist(), "u0": r.u[0].tolist(), "misses": rep["misses"] - before["misses"],
                     "compiled": sorted(set(rep["compiled"]) - set(before["compiled"])),
                     "stale": sorted(set(rep["stale_names"]) - set(before["stale_names"]))}
    out["entries"] = sorted(set(cache_report()["loaded"]) | set(cache_report()["saved"]))
    print(json.dumps(out))
""")


def _run(pkg_root, cache, laws):
    env = dict(os.environ, PYTHONPATH=str(pkg_root), NUMBA_CACHE_DIR=str(cache), FLEXJOINT_COMPILE_HELPER="0")
    env.pop("NUMBA_DISABLE_JIT", None)
    p = subprocess.run([sys.executable, "-c", _RUN, ",".join(laws)], env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="nothing is compiled without the JIT")
def test_an_edited_law_recompiles_itself_and_nothing_else(tmp_path):
    """A copy of the package runs two laws (loading what the suite's cache holds); their cache entries are copied
    to a fresh cache.  Then: an edit of one law's torque recompiles that law and the engine that ran it (the
    entries it was built into are refused as stale), its result changes by exactly the edit, and the other law
    compiles nothing; a docstring edit recompiles nothing."""
    root = tmp_path / "src"
    shutil.copytree(PKG, root / "flexjoint", ignore=shutil.ignore_patterns("__pycache__"))
    first = _run(root, os.environ.get("NUMBA_CACHE_DIR") or str(Path(flexjoint._jit.CACHE_DIR).parent),
                 ["spong-composite", "pd-gravity"])
    cache = tmp_path / "cache"
    (cache / "kernels").mkdir(parents=True)
    for e in first["entries"]:
        for suffix in ("c", "d"):
            shutil.copy(e[:-1] + suffix, cache / "kernels")

    law = root / "flexjoint" / "controllers" / "pd_gravity.py"
    src = law.read_text()
    line = "        w[wl.u + i * S] = sig[S_pd + i * S] + sig[S_ff + i * S]"
    assert src.count(line) == 1
    law.write_text(src.replace(line, line + " + 0.25"))                  # u + 0.25 Nm on every joint
    other = root / "flexjoint" / "controllers" / "spong_composite.py"
    doc = '    """Composite control: u -> w'
    assert other.read_text().count(doc) >= 1
    other.write_text(other.read_text().replace(doc, doc + " (a docstring edited)", 1))

    second = _run(root, cache, ["spong-composite", "pd-gravity"])
    assert second["spong-composite"]["misses"] == 0, second["spong-composite"]
    assert second["spong-composite"]["u"] == first["spong-composite"]["u"]
    assert "flexjoint.controllers.pd_gravity.pd_gravity_kernel" in second["pd-gravity"]["compiled"]
    assert "flexjoint.simulation.engine.rk4_core" in second["pd-gravity"]["compiled"]
    assert "flexjoint.simulation.engine.rk4_core" in second["pd-gravity"]["stale"]       # refused, not reused
    # never stale: the first torque is the edit's, and the run goes on from it
    du0 = np.array(second["pd-gravity"]["u0"]) - np.array(first["pd-gravity"]["u0"])
    np.testing.assert_allclose(du0, 0.25, rtol=0, atol=1e-9)
    assert second["pd-gravity"]["u"] != first["pd-gravity"]["u"]
    third = _run(root, cache, ["spong-composite", "pd-gravity"])            # and now both load from disk
    assert third["spong-composite"]["misses"] == third["pd-gravity"]["misses"] == 0
    assert third["pd-gravity"]["u"] == second["pd-gravity"]["u"]


# ---- fingerprints: what changes them and what does not

_K = 3.0


def _f_const(x):
    return x * _K


def _f_opts_py(x):
    return x + 1.0


_f_opts = None


def test_fingerprint_covers_code_constants_and_frozen_globals_not_docstrings(monkeypatch):
    dep = (__name__, "_f_const")
    base = _cache.fingerprint(dep)
    assert base is not None
    _cache._FP.clear()
    monkeypatch.setattr(sys.modules[__name__], "_K", 4.0)               # numba freezes the global: a new key
    assert _cache.fingerprint(dep) != base
    _cache._FP.clear()
    monkeypatch.setattr(sys.modules[__name__], "_K", 3.0)
    assert _cache.fingerprint(dep) == base
    _cache._FP.clear()

    def g(x):
        """A docstring."""
        return x * 2.0

    def g_doc(x):
        """Another docstring."""
        return x * 2.0

    def g_code(x):
        """A docstring."""
        return x * 2.5
    fp = []
    for fn in (g, g_doc, g_code):
        import hashlib
        h = hashlib.sha256()
        _cache._function_fp(fn, h)
        fp.append(h.hexdigest())
    assert fp[0] == fp[1] and fp[0] != fp[2]


def test_the_fingerprint_of_a_compiled_function_covers_its_decorator_options(monkeypatch):
    """A compiled function's options are compiled in and live on its decorator line, in no code object:
    making rk4_core release the GIL (nogil) once loaded the old machine code, which held it.  The same code
    under other options has another fingerprint; the same options give the same one."""
    import numba
    mod = sys.modules[__name__]
    fps = {}
    for label, opts in (("plain", {}), ("nogil", {"nogil": True}), ("plain again", {}),
                        ("error_model", {"error_model": "numpy"})):
        monkeypatch.setattr(mod, "_f_opts", numba.njit(**opts)(_f_opts_py))
        _cache._FP.clear()
        fps[label] = _cache.fingerprint((__name__, "_f_opts"))
    _cache._FP.clear()
    assert fps["plain"] == fps["plain again"]
    assert len({fps["plain"], fps["nogil"], fps["error_model"]}) == 3, fps


def test_a_vanished_definition_has_no_fingerprint():
    assert _cache.fingerprint((__name__, "no_such_function")) is None
    assert _cache.fingerprint(("flexjoint.no_such_module", "f")) is None


@njit(nrt=False)
def _callee(x):
    return x + 1.0


@njit(nrt=False)
def _caller(x):
    return _callee(x) * 2.0


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="nothing is compiled without the JIT")
def test_the_dependencies_of_a_caller_hold_its_callees():
    assert _caller(1.0) == 4.0
    cres = _caller.overloads[_caller.signatures[0]]
    deps = _cache._LIB_DEPS[id(cres.library)][1]
    assert (__name__, "_caller") in deps and (__name__, "_callee") in deps


def test_concurrent_writers_leave_whole_entries(tmp_path):
    """Entries are written atomically: a reader sees a whole old file or a whole new one."""
    p = str(tmp_path / "x.nbc")
    assert _cache._write(p, b"a" * 1000)
    assert _cache._write(p, b"b" * 10)
    assert Path(p).read_bytes() == b"b" * 10
    assert [q.name for q in tmp_path.iterdir()] == ["x.nbc"]                # no temporary left behind
