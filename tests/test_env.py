"""The Gymnasium environment: API checks, seeding, episode ends, and a short TRPO run."""

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from vt_drake.learning.model import MultimodalModel
from vt_drake.learning.train import save_checkpoint
from vt_drake.rl.env import PegInsertionEnv


@pytest.fixture(scope="module")
def representation(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("repr") / "representation.pt"
    save_checkpoint(path, MultimodalModel(), None, 0)
    return path


def test_check_env_raw_and_representation(scenario, representation):
    check_env(PegInsertionEnv(scenario, max_steps=10), skip_render_check=True)
    env = PegInsertionEnv(scenario, checkpoint=representation, max_steps=10)
    check_env(env, skip_render_check=True)
    observation, _ = env.reset(seed=0)
    assert observation.shape == (128,) and observation.dtype == np.float32


def test_seeding_is_reproducible(scenario):
    env = PegInsertionEnv(scenario, max_steps=10)
    first, info = env.reset(seed=5)
    again, info_again = env.reset(seed=5)
    other, info_other = env.reset(seed=6)
    assert info["episode_seed"] == info_again["episode_seed"] != info_other["episode_seed"]
    np.testing.assert_array_equal(first["proprio"], again["proprio"])
    assert not np.array_equal(first["proprio"], other["proprio"])


def test_reward_truncation_and_stage(scenario):
    env = PegInsertionEnv(scenario, max_steps=3)
    env.reset(seed=1)
    ends = []
    for _ in range(3):
        _, reward, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
        assert 0 < reward <= scenario.reward.c_r and info["stage"] == "failed"  # still in the air
        ends.append((terminated, truncated))
    assert ends == [(False, False), (False, False), (False, True)]


def test_terminates_when_the_insertion_completes(scenario):
    env = PegInsertionEnv(scenario, max_steps=200)
    env.reset(seed=2)
    for _ in range(200):  # a crude scripted policy on the privileged hole pose
        s = env._port("task.peg_in_hole")[:3]
        aligned = np.hypot(*s[:2]) < 0.0005 or s[2] < 0.0
        dz = -0.003 if aligned else 0.5 * (0.015 - s[2])  # the hole frame's axes are W's (box yaw 0)
        action = np.clip([-0.5 * s[0], -0.5 * s[1], dz], -0.01, 0.01)
        _, reward, terminated, truncated, info = env.step(action.astype(np.float32))
        if terminated or truncated:
            break
    assert terminated and info["stage"] == "completed" and reward == scenario.reward.completion


@pytest.mark.slow
def test_short_trpo_run_writes_its_outputs_and_evaluates(scenario, representation, tmp_path):
    import json

    from sb3_contrib import TRPO

    from sims.evaluate import main as evaluate
    from sims.train_policy import main as train
    from vt_drake.policies.torch_policy import TorchPolicy
    from vt_drake.reporting import read_csv

    budget = {"episodes": 4, "max_steps": 16, "eval_every": 2, "eval_trials": 1, "n_steps": 32}
    flags = [f"--{name.replace('_', '-')}={value}" for name, value in budget.items()]
    train(["--representation", str(representation), "--out", str(tmp_path), *flags])
    assert budget.items() <= json.loads((tmp_path / "config.json").read_text()).items()  # the overrides ran
    curve = read_csv(tmp_path / "curve.csv")
    assert [row["episodes"] for row in curve] == [2, 4]
    assert all(
        0 <= row["normalized_reward_mean"] <= 1
        and abs(sum(row[s] for s in ("completed", "inserted", "touched", "failed")) - 1) < 1e-9
        for row in curve
    )
    assert (tmp_path / "trpo.zip").exists() and (tmp_path / "curve.csv").exists()
    assert (tmp_path / "curve.png").stat().st_size > 5000
    # The exported actor (policy.pt, what TorchPolicy runs) is sb3's policy: same mean action, in metres.
    trained = TRPO.load(tmp_path / "trpo.zip")
    network = TorchPolicy(tmp_path / "policy.pt", 0.05).network
    z = np.random.default_rng(0).normal(size=(5, 128)).astype(np.float32)
    expected = trained.predict(z, deterministic=True)[0] * scenario.control.max_action
    with torch.no_grad():
        mean = network(torch.from_numpy(z))[0].numpy()
    np.testing.assert_allclose(np.clip(mean, -0.01, 0.01), expected, rtol=1e-5, atol=1e-8)
    evaluate(["--policy", str(tmp_path / "policy.pt"), "--episodes", "2", "--max-steps", "8"])
    result = json.loads((tmp_path / "policy.evaluation.json").read_text())
    assert result["failed"] + result["touched"] + result["inserted"] + result["completed"] == pytest.approx(1)


@pytest.mark.slow
def test_vector_env_steps_in_worker_processes(scenario, representation):
    from vt_drake.rl.env import make_vector_env

    vector = make_vector_env(2, scenario="square", checkpoint=str(representation), max_steps=5)
    try:
        observations = vector.reset()
        assert observations.shape == (2, 128)
        observations, rewards, dones, infos = vector.step(np.zeros((2, 3), dtype=np.float32))
        assert observations.shape == (2, 128) and rewards.shape == (2,) and all("stage" in i for i in infos)
        assert not np.array_equal(observations[0], observations[1])  # differently seeded episodes
    finally:
        vector.close()
