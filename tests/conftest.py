import pytest

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.recording.recorder import McapSink
from vt_drake.scenario import load_scenario
from vt_drake.station import build_station


@pytest.fixture(scope="session")
def scenario():
    return load_scenario("square")


@pytest.fixture(scope="session")
def station(scenario):
    return build_station(scenario)


@pytest.fixture(scope="session")
def recorded(scenario, tmp_path_factory):
    """(path, EpisodeResult): 1 s of the default scenario, heuristic, seed 4, every topic recorded."""
    path = tmp_path_factory.mktemp("logs") / "golden.mcap"
    loop = build_closed_loop(scenario, "heuristic", record=True)
    with McapSink(path, scenario) as sink:
        result = run_episode(loop, seed=4, duration=1.0, stop_on_completion=False, sink=sink)
    return path, result


@pytest.fixture(scope="session")
def collection(tmp_path_factory):
    """A small vt-collect folder: 4 episodes (random and heuristic) of at most 16 steps."""
    from vt_drake.dataset.collect import collect

    folder = tmp_path_factory.mktemp("collection")
    collect(folder, episodes=4, workers=2, shapes=["square", "triangular"], max_steps=16, progress=False)
    return folder
