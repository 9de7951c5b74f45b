import dataclasses

import numpy as np
import pytest

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.policies.observation import hole_memory
from vt_drake.recording.recorder import McapSink
from vt_drake.scenario import RecordingConfig, TopicConfig, load_scenario
from vt_drake.station import build_station


@pytest.fixture(scope="session")
def scenario():
    return load_scenario("square")


@pytest.fixture(scope="session")
def station(scenario):
    return build_station(scenario)


@pytest.fixture(scope="session")
def every_topic(scenario):
    """The default scenario recording every topic: depth and labels too (off by default)."""
    topics = {name: TopicConfig() for name in ("/camera/depth", "/camera/label")}
    return dataclasses.replace(scenario, recording=RecordingConfig(topics=topics))


def _record(scenario, path):
    loop = build_closed_loop(scenario, "heuristic", record=True)
    with McapSink(path, scenario) as sink:
        result = run_episode(loop, seed=4, duration=1.0, stop_on_completion=False, sink=sink)
    return path, result


@pytest.fixture(scope="session")
def recorded(every_topic, tmp_path_factory):
    """(path, EpisodeResult): 1 s of the default scenario, heuristic, seed 4, every topic recorded."""
    return _record(every_topic, tmp_path_factory.mktemp("logs") / "golden.mcap")


@pytest.fixture(scope="session")
def recorded_default(scenario, tmp_path_factory):
    """(path, EpisodeResult): the same episode as ``recorded``, its default topics (no depth, no labels)."""
    return _record(scenario, tmp_path_factory.mktemp("logs") / "default.mcap")


@pytest.fixture(scope="session")
def collection(tmp_path_factory):
    """A small vt-collect folder: 4 episodes (random and heuristic) of at most 16 steps."""
    from vt_drake.dataset.collect import collect

    folder = tmp_path_factory.mktemp("collection")
    collect(folder, episodes=4, workers=2, shapes=["square", "triangular"], max_steps=16, progress=False)
    return folder


@pytest.fixture(scope="session")
def contact_episodes(tmp_path_factory):
    """Four heuristic episodes of at most 60 steps whose believed hole is off: they land on the rim and press
    (two train, one val, one test)."""
    from vt_drake.dataset.collect import collect

    folder = tmp_path_factory.mktemp("contact")
    collect(folder, episodes=4, workers=2, shapes=["square"], random_share=0.0, max_steps=60, progress=False)
    return folder


def _features_alongside(env, loop, simulator, steps: int):
    """Steps the loop's simulator policy step by policy step, and yields the env's observation of each step
    (evaluated on the loop's Context) after checking that the deployed policy's features are exactly it."""
    context = simulator.get_mutable_context()
    env._loop, env._context = loop, context
    env._memory = hole_memory(env.observation_kind, env.encoder)  # a new episode's, as env.reset makes it
    for k in range(steps):
        if k:
            simulator.AdvanceTo(k * 0.05)
        observation = env._observation()
        simulator.AdvanceTo(k * 0.05 + 0.001)  # the decision of t_k is in the state
        np.testing.assert_array_equal(loop.diagram.GetOutputPort("policy.features").Eval(context), observation)
        yield observation


@pytest.fixture
def features_alongside():
    """``_features_alongside``: the deployed policy's features against the env's observation, step by step."""
    return _features_alongside
