import pytest

from vt_drake.scenario import load_scenario
from vt_drake.station import build_station


@pytest.fixture(scope="session")
def scenario():
    return load_scenario("square")


@pytest.fixture(scope="session")
def station(scenario):
    return build_station(scenario)
