import pytest

from declutter.simulation.world import World


@pytest.fixture
def world():
    w = World()
    yield w
    w.close()


@pytest.fixture(scope="session")
def scene_data(tmp_path_factory):
    """Two rendered perception scenes (one sparse, one dense), shared by the perception tests."""
    from declutter.perception.data import generate

    out = tmp_path_factory.mktemp("segdata")
    generate(out, 2, seed=7, objects="train", workers=1)
    return out
