"""TorchPolicy: sampled at 50 ms, deterministic in evaluation, reproducible from its checkpoint."""

import numpy as np
import pytest
import torch
from pydrake.systems.analysis import Simulator

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.learning.model import MultimodalModel
from vt_drake.learning.train import save_checkpoint
from vt_drake.policies.torch_policy import PolicyNetwork, TorchPolicy, make_torch_policy, save_policy


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    folder = tmp_path_factory.mktemp("policy")
    torch.manual_seed(0)
    representation = folder / "representation.pt"
    save_checkpoint(representation, MultimodalModel(), None, 0)
    network = PolicyNetwork()
    with torch.no_grad():
        network.action_net.weight.mul_(20)  # a policy whose output visibly follows its inputs
    save_policy(folder / "policy.pt", representation, network)
    return folder / "policy.pt"


def test_action_changes_only_at_policy_steps(checkpoint, scenario):
    loop = build_closed_loop(scenario, make_torch_policy(checkpoint, scenario))
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    loop.reset(context, 0)
    simulator.Initialize()
    action = loop.diagram.GetOutputPort("policy.action")
    held = []
    for step in range(1, 5):
        values = []
        for t in np.linspace(0.05 * step + 0.001, 0.05 * (step + 1) - 0.001, 4):
            simulator.AdvanceTo(t)
            values.append(action.Eval(context).copy())
        assert all(np.array_equal(values[0], v) for v in values)  # held within the step
        held.append(values[0])
    assert not np.array_equal(held[0], held[-1])  # it does act on new observations
    assert np.all(np.abs(np.array(held)) <= scenario.control.max_action)


def test_deterministic_in_evaluation_and_seeded_when_stochastic(checkpoint, scenario):
    def final(stochastic, seed):
        loop = build_closed_loop(scenario, make_torch_policy(checkpoint, scenario, stochastic))
        return run_episode(loop, seed, 0.3).final_state

    # Two VTK render contexts can differ by a colour level here and there (see test_recording),
    # so runs that read the camera agree to rounding, not bit for bit; the trajectory generator
    # integrates actions (target += Δx), so those 1e-6-sized action differences add up over the
    # episode to about 1e-5 in the state (m, rad, m/s): 1e-4 bounds them, while another seed
    # moves the state by centimetres (below).
    np.testing.assert_allclose(final(False, 1), final(False, 1), rtol=0, atol=1e-4)
    np.testing.assert_allclose(final(True, 1), final(True, 1), rtol=0, atol=1e-4)
    assert np.abs(final(True, 1) - final(True, 2)).max() > 1e-3
    assert not np.array_equal(final(True, 1), final(True, 2))
    assert not np.array_equal(final(True, 1), final(False, 1))


def test_checkpoint_reproduces_the_actions(checkpoint, scenario):
    actions = []
    for _ in range(2):  # two independent loads of the same file
        loop = build_closed_loop(scenario, make_torch_policy(checkpoint, scenario))
        result = run_episode(loop, 3, 0.2)
        actions.append(result.station_output(loop, "policy.action"))
    np.testing.assert_allclose(actions[0], actions[1], rtol=1e-6, atol=1e-8)  # renders: see above


def test_features_are_recorded_with_the_actions(checkpoint, scenario, tmp_path):
    """/policy/features holds, at each policy step, the representation the action came from."""
    from vt_drake.recording.reader import open_log
    from vt_drake.recording.recorder import McapSink

    loop = build_closed_loop(scenario, make_torch_policy(checkpoint, scenario), record=True)
    with McapSink(tmp_path / "run.mcap", scenario) as sink:
        run_episode(loop, 5, 0.3, sink=sink)
    log = open_log(tmp_path / "run.mcap")
    assert log.topics()["/policy/features"] == ("vt_drake.Features", 6)
    episode = log.load_episode(0)
    policy = TorchPolicy(checkpoint, scenario.control.policy_period)
    with torch.no_grad():
        expected = policy.network(torch.from_numpy(episode["features"]).float())[0].numpy()
    np.testing.assert_allclose(np.clip(expected, -0.01, 0.01), episode["action"], rtol=1e-5, atol=1e-7)
    assert episode["features"].shape == (6, 128) and np.ptp(episode["features"], axis=0).max() > 0
