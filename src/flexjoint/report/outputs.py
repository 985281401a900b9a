"""Where outputs land: paths checked before any work, files staged in a temporary folder and moved into
place, stale staging folders of killed runs removed, and strict JSON (no NaN, no Infinity).

Staging folders are named ``.flexjoint-<pid>-<host>-<random>`` beside the
output; one made on this machine whose process no longer runs (a run killed
with ``kill -9``) is removed by the next command that writes beside it.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import socket
import shutil
import tempfile
from pathlib import Path

from .._json import dumps, finite_json  # noqa: F401  (strict JSON lives in the core, for every floor)
from .._cache import pid_alive

PREFIX = ".flexjoint-"
#: What a null in flexjoint's JSON means (strict JSON has no NaN or Infinity).
NULL_NOTE = "null: a number that is not finite (NaN or infinity); a metric's entry gives the reason"


def _nearest_existing(p: Path) -> Path:
    p = p.absolute()
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def _writable(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` (a probe, so read-only file systems count too)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        fd, name = tempfile.mkstemp(prefix=PREFIX + "probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(name)
    return True


def check_out_dir(path, flag: str = "--out") -> Path:
    """An output folder that can be written: not empty, not a file, not inside a file, writable."""
    if path is None or str(path).strip() == "":
        raise ValueError(f"{flag}: an empty path; give an output folder, e.g. {flag} results/run")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{flag}: {str(p)!r} is an existing file; give a folder (new or existing)")
    base = _nearest_existing(p)
    if not base.is_dir():
        raise ValueError(f"{flag}: {str(base)!r} is a file, so {str(p)!r} cannot be a folder inside it")
    if not _writable(base):
        raise ValueError(f"{flag}: {str(base)!r} is not writable; choose a folder you can write to")
    return p


def check_out_file(path, flag: str = "--out", suffix: str = ".parquet") -> Path:
    """An output file that can be written: not empty, not a folder, not inside a file, writable."""
    if path is None or str(path).strip() == "":
        raise ValueError(f"{flag}: an empty path; give a file, e.g. {flag} sweep{suffix}")
    p = Path(path)
    if p.is_dir() or str(path).endswith(("/", os.sep)):
        raise ValueError(f"{flag}: {str(p)!r} is a folder; give a file, e.g. {flag} {p / ('sweep' + suffix)}")
    base = _nearest_existing(p.parent)
    if not base.is_dir():
        raise ValueError(f"{flag}: {str(base)!r} is a file, so {str(p)!r} cannot be inside it")
    if not _writable(base):
        raise ValueError(f"{flag}: {str(base)!r} is not writable; choose a folder you can write to")
    return p


def _host() -> str:
    return hashlib.sha1(socket.gethostname().encode()).hexdigest()[:8]


def clean_stale(folder: Path) -> list[Path]:
    """Remove staging folders in ``folder`` left by processes that no longer run; returns them."""
    removed = []
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return removed
    for e in entries:
        if not e.name.startswith(PREFIX) or not e.is_dir():
            continue
        parts = e.name[len(PREFIX):].split("-")
        if len(parts) < 3 or not parts[0].isdigit() or parts[1] != _host():
            continue                       # not ours to judge: another machine's, or not a staging folder
        pid = int(parts[0])
        if pid != os.getpid() and not pid_alive(pid):
            shutil.rmtree(e, ignore_errors=True)
            removed.append(e)
    return removed


@contextlib.contextmanager
def staged(out: Path):
    """A temporary folder beside ``out``; on success its files are moved into ``out`` (``written`` lists them)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    clean_stale(out.parent)
    tmp = Path(tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}-{_host()}-", dir=out.parent))
    written: list[Path] = []
    try:
        yield tmp, written
        out.mkdir(parents=True, exist_ok=True)
        for f in sorted(tmp.iterdir()):
            dest = out / f.name
            shutil.move(str(f), dest)
            written.append(dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

