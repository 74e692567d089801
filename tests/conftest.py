import pytest

from declutter.simulation.world import World


@pytest.fixture
def world():
    w = World()
    yield w
    w.close()
