import pytest

from irsfusion import trajectory
from irsfusion.scenario import load_scenario


@pytest.fixture(scope="session")
def algiers():
    return load_scenario(None)


@pytest.fixture(scope="session")
def algiers_truth(algiers):
    """Truth of the default one-hour flight (generated once per test session)."""
    return trajectory.generate(algiers.initial, algiers.segments, algiers.dt)


def nav0_of(truth, k=0):
    return truth.nav_state(k)
