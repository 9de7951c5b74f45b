"""Demonstrations and DAgger: the expert's actions in the policy's normalised space, the returns a critic
learns, and a run that clones its policy from the heuristic before TRPO."""

import dataclasses
import json

import numpy as np
import pytest

from vt_drake.policies.torch_policy import ACTION_MAPS
from vt_drake.rl.demonstrations import discounted, normalised_action


@pytest.mark.parametrize("action_map", sorted(ACTION_MAPS))
def test_normalised_action_inverts_each_action_map(action_map):
    a = np.array([-1.0, -0.37, 0.0, 0.05, 0.8, 1.0])
    delta = 0.01 * ACTION_MAPS[action_map](a)
    np.testing.assert_allclose(normalised_action(delta, 0.01, action_map), a, atol=1e-6)
    np.testing.assert_array_equal(normalised_action([0.02, -0.5], 0.01, action_map), [1.0, -1.0])  # clipped


def test_discounted_sums_restart_at_each_episode():
    rewards, done = np.array([1.0, 2.0, 4.0, 1.0, 1.0]), np.array([False, False, True, False, True])
    np.testing.assert_allclose(discounted(rewards, done, 0.5, backward=True), [3.0, 4.0, 4.0, 1.5, 1.0])
    np.testing.assert_allclose(discounted(rewards, done, 0.5, backward=False), [1.0, 2.5, 5.25, 1.0, 1.5])


def test_a_run_clones_the_heuristic_and_dagger_relabels_the_clones_episodes(tmp_path):
    """demonstrations=2, dagger=1: the heuristic's two episodes (completed, no contact: it knows the hole),
    then two driven by the clone (with its exploration noise) and labelled by the heuristic; the curve's
    first row is the clone before any TRPO update, and a resumed run reads the demonstrations back instead
    of collecting them again, and fits the same clone from them."""
    import torch

    from vt_drake.policies.torch_policy import load_policy
    from vt_drake.rl.trpo import TrpoConfig, train_policy

    config = TrpoConfig(
        observation="state", representation=None, normalize=True, out=str(tmp_path), episodes=1, max_steps=60,
        eval_every=1, eval_trials=1, n_steps=8, end_at_completion=True, demonstrations=2, dagger=1,
        dagger_stochastic=True, clone_epochs=20,
    )  # fmt: skip
    curve = train_policy(config, progress=False)
    summary = json.loads((tmp_path / "demonstrations.json").read_text())
    first, second = summary["rounds"]
    assert (first["driver"], first["outcomes"], first["peak_contact_force_max"]) == ("heuristic", {"completed": 2}, 0)
    assert second["driver"] == "clone" and second["episodes"] == 2
    assert summary["env_steps"] == first["env_steps"] + second["env_steps"]
    with np.load(tmp_path / "demonstrations.npz") as saved:
        assert len(saved["observation"]) == len(saved["action"]) == summary["env_steps"]
        assert np.all(np.abs(saved["action"]) <= 1)
    assert [row["episodes"] for row in curve][:1] == [0]
    assert load_policy(tmp_path / "clone.pt")[2] == "state"  # the clone before TRPO, kept beside policy.pt
    collected = (tmp_path / "demonstrations.npz").stat().st_mtime_ns
    cloned = load_policy(tmp_path / "clone.pt")[0].state_dict()
    (tmp_path / "progress.json").unlink()  # as if it had stopped before its first TRPO update: starts over
    train_policy(config, progress=False)
    assert (tmp_path / "demonstrations.npz").stat().st_mtime_ns == collected
    again = load_policy(tmp_path / "clone.pt")[0].state_dict()  # fit again round by round: the same clone
    assert all(torch.equal(again[key], value) for key, value in cloned.items())


def test_dagger_in_stages_collects_and_clones_what_one_stage_does(tmp_path):
    """max_minutes 0 ends a stage after each DAgger round (saved: nothing cloned yet, no evaluation); the
    reruns go on from the rounds saved, and the third stage's clone and demonstrations equal a run's in
    one stage, bit for bit."""
    import torch

    from vt_drake.policies.torch_policy import load_policy
    from vt_drake.rl.trpo import TrpoConfig, train_policy

    config = TrpoConfig(
        observation="state", representation=None, normalize=True, episodes=0, max_steps=30, eval_trials=1,
        n_steps=8, demonstrations=1, dagger=2, dagger_stochastic=True, clone_epochs=5,
    )  # fmt: skip
    staged, whole = (dataclasses.replace(config, out=str(tmp_path / name)) for name in ("staged", "whole"))
    for rounds in (1, 2):
        assert train_policy(staged, progress=False, max_minutes=0) == []
        assert len(json.loads((tmp_path / "staged" / "demonstrations.json").read_text())["rounds"]) == rounds
        assert not (tmp_path / "staged" / "clone.pt").exists() and not (tmp_path / "staged" / "progress.json").exists()
    assert [row["episodes"] for row in train_policy(staged, progress=False)] == [0]
    train_policy(whole, progress=False)
    for name in ("clone.pt", "demonstrations.npz", "demonstrations.json"):
        a, b = (tmp_path / folder / name for folder in ("staged", "whole"))
        if name.endswith(".pt"):
            a, b = (load_policy(path)[0].state_dict() for path in (a, b))
            assert all(torch.equal(a[key], b[key]) for key in a)
        elif name.endswith(".npz"):
            with np.load(a) as one, np.load(b) as other:
                assert all(np.array_equal(one[key], other[key]) for key in other) and set(one) == set(other)
        else:
            assert a.read_text() == b.read_text()


def test_a_run_of_no_episodes_is_the_clone_and_no_trpo_update(tmp_path):
    """episodes=0 with demonstrations: the clone is the run's policy and its curve one row (episode 0); the
    same command again finds it done; episodes=0 with nothing to clone is a named error."""
    import torch

    from vt_drake.policies.torch_policy import load_policy
    from vt_drake.rl.trpo import TrpoConfig, train_policy

    config = TrpoConfig(
        observation="state", representation=None, normalize=True, out=str(tmp_path), episodes=0, max_steps=60,
        eval_trials=1, n_steps=8, demonstrations=1, clone_epochs=5,
    )  # fmt: skip
    curve = train_policy(config, progress=False)
    assert [row["episodes"] for row in curve] == [0]
    policy, cloned = (load_policy(tmp_path / name)[0].state_dict() for name in ("policy.pt", "clone.pt"))
    assert all(torch.equal(policy[key], cloned[key]) for key in cloned)
    assert json.loads((tmp_path / "progress.json").read_text())["episodes"] == 0
    saved = (tmp_path / "policy.pt").stat().st_mtime_ns
    assert [row["episodes"] for row in train_policy(config, progress=False)] == [0]
    assert (tmp_path / "policy.pt").stat().st_mtime_ns == saved
    with pytest.raises(ValueError, match="episodes 0"):
        train_policy(dataclasses.replace(config, demonstrations=0, out=str(tmp_path / "none")), progress=False)


def test_the_training_scenario_takes_the_runs_reward_and_heuristic_settings(tmp_path):
    """reward and heuristic (the demonstrations' teacher) settings go into the run's scenario.yaml, numbers
    and words (search: offset) alike; a key that is no such setting, or a value of the wrong type or outside
    the scenario's choices, is a named error."""
    from vt_drake.rl.trpo import TrpoConfig, _training_scenario
    from vt_drake.scenario import load_scenario

    config = TrpoConfig(reward={"stop_reward": -10.0}, heuristic={"label_aligned": 0.002})
    scenario = load_scenario(_training_scenario(config, tmp_path))
    assert (scenario.reward.stop_reward, scenario.heuristic.label_aligned) == (-10.0, 0.002)
    assert scenario.heuristic.aligned == load_scenario("square").heuristic.aligned
    with pytest.raises(ValueError, match=r"heuristic: \['gain_typo'\] are not heuristic settings"):
        _training_scenario(TrpoConfig(heuristic={"gain_typo": 1.0}), tmp_path)
    searching = load_scenario(_training_scenario(TrpoConfig(heuristic={"search": "offset", "gain": 0.2}), tmp_path))
    assert (searching.heuristic.search, searching.heuristic.gain) == ("offset", 0.2)
    with pytest.raises(ValueError, match=r"heuristic \{'gain': 'fast'\}: could not convert"):
        _training_scenario(TrpoConfig(heuristic={"gain": "fast"}), tmp_path)
    with pytest.raises(ValueError, match=r"heuristic.search: 'spiral' is not one of"):
        _training_scenario(TrpoConfig(heuristic={"search": "spiral"}), tmp_path)


@pytest.mark.slow
def test_demonstrations_collected_by_several_workers_are_the_same_episodes():
    """Each episode depends on its seed alone: two Ray workers collect the same arrays, in episode order,
    with a (random) student driving with its exploration noise and the heuristic labelling."""
    import torch

    from vt_drake.policies.torch_policy import PolicyNetwork
    from vt_drake.rl.demonstrations import collect_demonstrations

    torch.manual_seed(0)
    student = PolicyNetwork(12, 16, 0.01, "mixed")
    env_args = {"scenario": "square", "max_steps": 15, "observation": "state"}
    serial, parallel = (
        collect_demonstrations(env_args, 3, 5, "mixed", student=student, first=2, stochastic=True, workers=w)
        for w in (1, 2)
    )
    assert sorted(serial) == sorted(parallel)
    assert all(np.array_equal(serial[key], parallel[key]) for key in serial)
    assert list(np.unique(parallel["episode"])) == [2, 3, 4]


def test_demonstrations_on_the_heads_belief_reach_for_the_heads_hole(tmp_path):
    """``expert_belief="head"`` reaches the teacher: its first action is the reach towards the hole it believes,
    gain · (believed centre − tip) clipped to a step (H's xy; the box's yaw is 0, so W's), where the
    plant-hole teacher's is towards the plant's hole."""
    import torch

    from vt_drake.learning.checkpoint import save_checkpoint
    from vt_drake.learning.model import ModelConfig, MultimodalModel
    from vt_drake.rl.demonstrations import DEMONSTRATION_WORKER, collect_demonstrations
    from vt_drake.rl.env import PegInsertionEnv, episode_seed

    torch.manual_seed(0)
    path = tmp_path / "head.pt"
    save_checkpoint(path, MultimodalModel(ModelConfig(hole_head=True)), None, 0)
    env_args = {"scenario": "square", "checkpoint": str(path), "max_steps": 2, "observation": "representation_head"}
    env = PegInsertionEnv(**env_args, expert="drives", expert_belief="head")
    env.reset(seed=int(episode_seed(5, DEMONSTRATION_WORKER, 0)))
    s_xy = env.station_output("task.peg_in_hole")[:2]
    gain, step = env.scenario.heuristic.gain, env.scenario.control.max_action
    for belief, centre in ((None, np.zeros(2)), ("head", env.head_belief_error())):
        rows = collect_demonstrations(env_args, 1, 5, "linear", expert_belief=belief)
        reach = rows["action"][0][:2] * step  # the linear map: Δx = max_action · a
        np.testing.assert_allclose(reach, np.clip(gain * (centre - s_xy), -step, step), atol=1e-9)
