"""TorchPolicy: sampled at 50 ms, deterministic in evaluation, reproducible from its checkpoint."""

import numpy as np
import pytest
import torch
from pydrake.systems.analysis import Simulator

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.learning.checkpoint import save_checkpoint
from vt_drake.learning.model import MultimodalModel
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


@pytest.fixture(scope="module")
def state_checkpoint(tmp_path_factory):
    """A privileged-state policy with observation statistics (as VecNormalize leaves them)."""
    torch.manual_seed(1)
    network = PolicyNetwork(12)
    with torch.no_grad():
        network.obs_mean.copy_(torch.linspace(-0.1, 0.1, 12))
        network.obs_std.copy_(torch.linspace(0.01, 1.0, 12))
        network.obs_clip.fill_(5.0)
        network.action_net.weight.mul_(20)
    path = tmp_path_factory.mktemp("state") / "policy.pt"
    save_policy(path, None, network, observation="state")
    return path


def test_deployed_state_policy_sees_what_the_env_trained_on(state_checkpoint, scenario, features_alongside):
    """One observation definition: TorchPolicy's features at step k are PegInsertionEnv's observation of the
    same station outputs (policies.observation; test_env checks it against the ground truth), and its action
    is the network's mean on it; the state policy reads no camera."""
    from vt_drake.rl.env import PegInsertionEnv

    policy = TorchPolicy(state_checkpoint, scenario.control.policy_period)
    assert not policy.HasInputPort("camera.rgb") and policy.HasInputPort("task.peg_in_hole")
    loop = build_closed_loop(scenario, make_torch_policy(state_checkpoint, scenario))
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    loop.reset(context, 7)
    simulator.Initialize()
    env = PegInsertionEnv(scenario, observation="state")  # its observation, evaluated on the loop's context
    for observation in features_alongside(env, loop, simulator, 4):
        with torch.no_grad():
            mean = policy.network(torch.from_numpy(observation)[None])[0][0].numpy()
        action = loop.diagram.GetOutputPort("policy.action").Eval(context)
        np.testing.assert_allclose(action, np.clip(mean, -0.01, 0.01), rtol=1e-6, atol=1e-9)
    assert np.abs(action).max() > 1e-4


def test_exported_actor_applies_vecnormalize_as_sb3_does(tmp_path):
    """PolicyNetwork.from_sb3 with a VecNormalize: the same mean action as sb3's predict on raw observations."""
    import gymnasium as gym
    from sb3_contrib import TRPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    class Toy(gym.Env):  # 4-d observations far from (0, 1), 3-d actions like the station's
        observation_space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (3,), np.float32)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return self._observation(), {}

        def _observation(self):
            return (5 + 3 * self.np_random.standard_normal(4)).astype(np.float32)

        def step(self, action):
            return self._observation(), -float(np.square(action).sum()), False, False, {}

    env = VecNormalize(DummyVecEnv([Toy]), clip_obs=2.0)
    model = TRPO("MlpPolicy", env, n_steps=64, batch_size=32, seed=0, policy_kwargs={"net_arch": [8, 8]})
    model.learn(128)  # the running statistics move away from (0, 1)
    assert np.abs(env.obs_rms.mean - 5).max() < 1 and np.abs(np.sqrt(env.obs_rms.var) - 3).max() < 1
    raw = (5 + 4 * np.random.default_rng(0).normal(size=(6, 4))).astype(np.float32)  # some beyond the clip
    expected = model.predict(env.normalize_obs(raw), deterministic=True)[0]
    network = PolicyNetwork.from_sb3(model.policy, 1.0, env)
    with torch.no_grad():
        mean = network(torch.from_numpy(raw))[0].numpy()
    np.testing.assert_allclose(np.clip(mean, -1, 1), np.clip(expected, -1, 1), rtol=1e-5, atol=1e-6)


def test_vt_sim_runs_and_records_a_policy_checkpoint(state_checkpoint, tmp_path, capsys):
    from sims.simulate import main as simulate
    from vt_drake.recording.reader import open_log

    log = tmp_path / "learned.mcap"
    simulate(["--policy", str(state_checkpoint), "--duration", "0.3", "--record", str(log)])
    assert "outcome:" in capsys.readouterr().out
    episode = open_log(log).load_episode(0)
    assert episode["features"].shape == (6, 12) and np.abs(episode["action"]).max() > 1e-4
    with pytest.raises(SystemExit, match="no checkpoint"):
        simulate(["--policy", str(tmp_path / "missing.pt")])
    with pytest.raises(SystemExit, match="expected one of"):
        simulate(["--policy", "scripted"])


def test_vt_sim_draws_the_diagram(tmp_path):
    """--diagram: an SVG of the loop with the station's systems (Graphviz's dot, which setup.sh installs)."""
    from sims.simulate import main as simulate

    path = tmp_path / "diagram.svg"
    simulate(["--duration", "0.05", "--diagram", str(path)])
    svg = path.read_text()
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
    for name in ("operational_space_controller", "plant_monitor", "task_reward", "policy.action"):
        assert name in svg, name


def test_the_cubic_action_map_in_training_and_deployment(scenario, tmp_path):
    """Δx = max_action · clip(a)³: the env wrapper training sees and PolicyNetwork.act (what TorchPolicy and the
    evaluations run) agree, and policy.pt keeps the map."""
    from vt_drake.policies.torch_policy import PolicyNetwork, load_policy, save_policy
    from vt_drake.rl.env import PegInsertionEnv, normalised_actions

    env = normalised_actions(PegInsertionEnv(scenario, max_steps=3, observation="state"), "cubic")
    env.reset(seed=0)
    inner = env.unwrapped
    env.step(np.array([0.5, -1.5, 0.0], dtype=np.float32))
    applied = inner._source.get_source_value(inner._source_context).get_value()
    np.testing.assert_allclose(applied, [0.01 * 0.125, -0.01, 0.0], rtol=1e-6)  # 0.5³ and a clipped -1
    torch.manual_seed(0)
    network = PolicyNetwork(12, 8, 0.01, "cubic")
    observation, noise = np.linspace(-1, 1, 12).astype(np.float32), np.array([0.3, -2.0, 1.0])
    with torch.no_grad():
        mean, std = network(torch.from_numpy(observation)[None])
        a = (mean[0].numpy() + std[0].numpy() * noise) / 0.01
        np.testing.assert_allclose(network.act(observation, noise), 0.01 * np.clip(a, -1, 1) ** 3, rtol=1e-6)
        np.testing.assert_allclose(network.act(observation), 0.01 * np.clip(mean[0].numpy() / 0.01, -1, 1) ** 3)
    save_policy(tmp_path / "policy.pt", None, network, "state")
    again = load_policy(tmp_path / "policy.pt")[0]
    assert again.action_map == "cubic"
    with torch.no_grad():
        np.testing.assert_array_equal(again.act(observation, noise), network.act(observation, noise))
    with pytest.raises(ValueError, match="action_map 'square'"):
        PolicyNetwork(12, 8, 0.01, "square")
    from vt_drake.policies.torch_policy import ACTION_MAPS

    mixed = ACTION_MAPS["mixed"]  # a / 4 + 3 a³ / 4: slope 1/4 at 0, the full step at 1
    assert mixed(0.5) == pytest.approx(0.125 + 0.75 * 0.125) and mixed(1.0) == 1.0 and mixed(-1.0) == -1.0
