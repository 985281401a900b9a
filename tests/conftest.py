import numpy as np
import pytest

from flexjoint import FlexibleJointPlant, section6_disturbance, section6_reference, two_link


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
