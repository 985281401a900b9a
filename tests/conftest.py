import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flexjoint import FlexibleJointPlant, section6_disturbance, section6_reference, two_link


def pytest_configure(config):
    """Start compiling the suite's engines on every core in the background (tests/_warmup.py), once per session
    (not in pytest-xdist's workers).  FLEXJOINT_TEST_WARMUP=0 turns it off."""
    if os.environ.get("PYTEST_XDIST_WORKER") or os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return
    if os.environ.get("FLEXJOINT_TEST_WARMUP", "1") == "0":
        return
    env = dict(os.environ, FLEXJOINT_COMPILE_HELPER="0")
    config._flexjoint_warmup = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("_warmup.py")), str(os.cpu_count() or 1)], env=env,
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def pytest_unconfigure(config):
    proc = getattr(config, "_flexjoint_warmup", None)
    if proc is not None and proc.poll() is None:           # the tests are done: what is left is not needed
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)


@pytest.fixture(scope="session")
def plant():
    return FlexibleJointPlant(two_link(), K=1e4)


@pytest.fixture(scope="session")
def ref():
    return section6_reference()


@pytest.fixture(scope="session")
def dist():
    return section6_disturbance()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
