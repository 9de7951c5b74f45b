"""The Gymnasium environment: API checks, seeding, episode ends, and a short TRPO run."""

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from vt_drake.learning.checkpoint import save_checkpoint
from vt_drake.learning.model import MultimodalModel
from vt_drake.rl.env import PegInsertionEnv
from vt_drake.scenario import SafetyConfig
from vt_drake.systems.task_reward import OUTCOMES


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


def scripted(env, depth: float, seed: int, steps: int):
    """A privileged scripted policy: align over the hole, then go to ``depth`` (m, hole frame z) and stay.
    Returns the rewards, the stage names and the info of the last step."""
    env.reset(seed=seed)
    rewards, stages = [], []
    for _ in range(steps):
        s = env._port("task.peg_in_hole")[:3]
        aligned = np.hypot(*s[:2]) < 0.0005 or s[2] < 0.0
        dz = np.clip(0.5 * (depth - s[2]), -0.003, 0.003) if aligned else 0.5 * (0.015 - s[2])
        action = np.clip([-0.5 * s[0], -0.5 * s[1], dz], -0.01, 0.01)  # the hole frame's axes are W's
        _, reward, terminated, truncated, info = env.step(action.astype(np.float32))
        rewards.append(reward)
        stages.append(info["stage"])
        if terminated or truncated:
            break
    return np.array(rewards), stages, info


def discounted(rewards, gamma):
    return float(np.sum(rewards * gamma ** np.arange(len(rewards))))


def test_a_protective_stop_ends_the_episode_where_it_trips(scenario):
    """The scripted descent reaches the hole's bottom at 3 mm per step (6 cm/s): on a real iiwa the impact
    trips the driver's joint-2 limit (60 N·m), so the episode ends there, terminated, with the stop's reward."""
    scenario = dataclasses.replace(scenario, reward=dataclasses.replace(scenario.reward, stop_reward=-10.0))
    env = PegInsertionEnv(scenario, max_steps=90, observation="state")
    rewards, stages, info = scripted(env, -0.04, 2, 90)
    assert len(rewards) < 90 and info["outcome"] == "stopped" and info["stop"].startswith("joint 2: ")
    stop = env.station_output("task.protective_stop")
    assert stop[2] > 60.0 and env.station_output("task.peak_external_torque")[1] == pytest.approx(stop[2])
    assert env._context.get_time() == pytest.approx(stop[1], abs=1.01e-3)  # it ended at the trip (1 plant step)
    assert stages[-1] == "completed"  # it reached the bottom, at a speed the real arm would not allow:
    assert rewards[-1] == pytest.approx(scenario.reward.completion - 10.0)  # the step's reward plus the stop's
    assert info["normalized_reward"] == pytest.approx((rewards.sum() + 10.0) / (90 * scenario.reward.completion))


def test_completing_and_staying_is_worth_most(scenario):
    """The paper's episode semantics: an episode runs its length whatever happens, and completing-and-staying
    has the highest return, then staying inserted, then hovering aligned, undiscounted and discounted; the
    alternative (end at completion, valued as staying) keeps the order under the discounted return. The
    paper's task: no protective stop (the scripted descent lands at 6 cm/s, which trips it: below)."""
    scenario = dataclasses.replace(scenario, safety=SafetyConfig(enabled=False))
    steps, gamma = 90, 0.99
    env = PegInsertionEnv(scenario, max_steps=steps, observation="state", gamma=gamma)
    depths = {"completed": -0.04, "inserted": -0.012, "aligned": 0.01}
    runs = {name: scripted(env, depth, 2, steps) for name, depth in depths.items()}
    for name, (rewards, stages, _) in runs.items():
        assert len(rewards) == steps  # never terminated: the episode runs its length
        assert stages[-1] == {"aligned": "failed"}.get(name, name)
    completed, inserted, aligned = (runs[n][0] for n in ("completed", "inserted", "aligned"))
    assert completed[-10:].tolist() == [scenario.reward.completion] * 10  # staying completed keeps paying
    assert completed.sum() > inserted.sum() > aligned.sum()
    assert discounted(completed, gamma) > discounted(inserted, gamma) > discounted(aligned, gamma)
    # The paper's normalised reward: the sum over the highest attainable, steps · completion reward.
    for rewards, _, info in runs.values():
        assert info["normalized_reward"] == pytest.approx(rewards.sum() / (steps * scenario.reward.completion))
    ending = PegInsertionEnv(scenario, max_steps=steps, observation="state", gamma=gamma, end_at_completion=True)
    rewards, stages, info = scripted(ending, -0.04, 2, steps)
    k = len(rewards)
    assert stages[-1] == "completed" and k < steps  # terminated at the completion
    assert rewards[-1] == pytest.approx(scenario.reward.completion * (1 + gamma / (1 - gamma)))
    np.testing.assert_allclose(rewards[:-1], completed[: k - 1])  # the same episode until then
    assert discounted(rewards, gamma) > discounted(inserted, gamma)
    # Normalised as staying completed: the steps it did not run count at the completion reward.
    expected = (completed[:k].sum() + (steps - k) * scenario.reward.completion) / (steps * scenario.reward.completion)
    assert info["normalized_reward"] == pytest.approx(expected)
    assert info["normalized_reward"] >= runs["completed"][2]["normalized_reward"]


def test_state_observation_is_the_ground_truth_and_renders_nothing(scenario):
    env = PegInsertionEnv(scenario, max_steps=5, observation="state")
    check_env(env, skip_render_check=True)
    observation, _ = env.reset(seed=3)
    for _ in range(3):
        observation, *_ = env.step(np.array([0.01, 0.0, -0.01], dtype=np.float32))
    assert observation.shape == (12,) and observation.dtype == np.float32
    np.testing.assert_allclose(observation[:3], env._port("task.peg_in_hole")[:3], rtol=1e-6)
    np.testing.assert_allclose(observation[3:6], env._port("robot.ee_velocity")[:3], rtol=1e-5, atol=1e-7)  # H ∥ W
    np.testing.assert_allclose(observation[6:], env._port("ft.window")[-6:], rtol=1e-6)
    assert observation[3] > 0.01  # it moves
    assert env.timings["render"] == 0


class Scripted:
    """A scripted policy in evaluate_network's interface: ``act(observation, noise)`` -> Δx (m)."""

    def __init__(self, action):
        self.action = action

    def act(self, observation, noise=None):
        return self.action(observation)


def test_env_evaluation_reports_the_plants_peak_contact_force(scenario):
    """Held still, the peg touches nothing (peak 0); steered onto the box top 2 cm beside the hole and
    pressed down at full speed, it lands hard (the paper's task; under the protective stop that landing
    ends the episode, stopped, and its record says so)."""
    from vt_drake.rl.evaluation import evaluate_network

    stopped = evaluate_network(
        Scripted(lambda o: np.clip(np.array([0.02, 0.0, -0.05]) - o[:3], -0.01, 0.01)),
        PegInsertionEnv(scenario, max_steps=40, observation="state"),
        1,
        0,
        True,
        forces=True,
    )
    (record,) = stopped["per_episode"]
    assert stopped["stopped"] == 1 and record["outcome"] == "stopped" and record["stop"].startswith("joint ")
    assert record["seed"] == 0 and len(record["peak_external_torque"]) == 7
    env = PegInsertionEnv(
        dataclasses.replace(scenario, safety=SafetyConfig(enabled=False)), max_steps=40, observation="state"
    )

    still = Scripted(lambda observation: np.zeros(3))
    # observation[:3] is p_HE (H is parallel to W)
    press_beside_the_hole = Scripted(lambda o: np.clip(np.array([0.02, 0.0, -0.05]) - o[:3], -0.01, 0.01))

    resting = evaluate_network(still, env, 1, 0, True, forces=True)
    pressed = evaluate_network(press_beside_the_hole, env, 1, 0, True, forces=True)
    assert resting["peak_contact_force_max"] == 0 and resting["completion_steps_mean"] is None
    assert pressed["touched"] == 1 and pressed["peak_contact_force_median"] == pressed["peak_contact_force_max"] > 20
    assert "peak_contact_force_max" not in evaluate_network(still, env, 1, 0, True)


def test_hole_error_offsets_the_state_observation_per_episode(scenario):
    """The believed hole centre is off by one seeded xy error per episode; the reward still reads the truth."""
    env = PegInsertionEnv(scenario, max_steps=5, observation="state", hole_error=0.005)
    offsets = []
    for episode in range(2):
        observation, _ = env.reset(seed=11 if episode == 0 else None)
        seen = []
        for _ in range(3):
            truth = env._port("task.peg_in_hole")[:3]
            seen.append(truth - observation[:3])
            observation, *_ = env.step(np.array([0.005, 0.0, 0.0], dtype=np.float32))
        np.testing.assert_allclose(seen, [seen[0]] * 3, atol=1e-7)  # constant within an episode
        assert abs(seen[0][2]) < 1e-7 and 0 < np.hypot(*seen[0][:2]) < 0.03
        offsets.append(seen[0])
    assert not np.allclose(offsets[0], offsets[1])  # drawn anew each episode
    again = PegInsertionEnv(scenario, max_steps=5, observation="state", hole_error=0.005)
    first, _ = again.reset(seed=11)
    np.testing.assert_allclose(again._port("task.peg_in_hole")[:3] - first[:3], offsets[0], atol=1e-7)  # seeded
    with pytest.raises(ValueError, match="state observation only"):
        PegInsertionEnv(scenario, hole_error=0.005)


def test_a_failed_step_ends_the_episode_with_a_warning(scenario, caplog):
    env = PegInsertionEnv(scenario, max_steps=5, observation="state")
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.float32))
    simulator = env._simulator

    class Failing:  # the simulator whose next advance fails, as a solver error would
        def AdvanceTo(self, t):
            raise RuntimeError("discrete solver failed")

    env._simulator = Failing()
    observation, reward, terminated, truncated, info = env.step(np.zeros(3, dtype=np.float32))
    assert (reward, terminated, truncated) == (0.0, False, True) and "solver failed" in info["error"]
    assert observation.shape == (12,) and 0 < info["normalized_reward"] < 0.1  # 2 of 5 steps, the first paid
    assert "the episode ends here" in caplog.text
    env._simulator = simulator
    env.reset(seed=1)  # the env goes on with the next episode
    assert env.step(np.zeros(3, dtype=np.float32))[3] is False


def test_a_failed_reset_draws_another_seed(scenario, monkeypatch, caplog):
    env = PegInsertionEnv(scenario, max_steps=5, observation="state")
    loop_type = type(env._loop)
    reset, calls = loop_type.reset, []

    def failing_once(loop, context, seed, draws):
        calls.append(seed)
        if len(calls) == 1:
            raise RuntimeError("IK: no start posture")
        reset(loop, context, seed, draws)

    monkeypatch.setattr(loop_type, "reset", failing_once)
    _, info = env.reset(seed=0)
    assert len(calls) == 2 and info["episode_seed"] == calls[1] != calls[0]
    assert "no start posture" in caplog.text


def test_a_given_episode_seed_runs_that_episode_and_its_failure_is_raised(scenario, monkeypatch):
    env = PegInsertionEnv(scenario, max_steps=5, observation="state")
    drawn, info = env.reset(seed=5)
    given, info_given = env.reset(seed=9, options={"episode_seed": info["episode_seed"]})
    assert info_given["episode_seed"] == info["episode_seed"]
    np.testing.assert_array_equal(given, drawn)

    def failing(loop, context, seed, draws):
        raise RuntimeError("IK: no start posture")

    monkeypatch.setattr(type(env._loop), "reset", failing)
    with pytest.raises(RuntimeError, match="no start posture"):  # not replaced by another episode
        env.reset(options={"episode_seed": 7})


def test_an_episode_seed_starts_the_heuristic_episode_or_with_deployed_the_learned_policy_episode(scenario, tmp_path):
    """A learned policy's noise source takes a number from the seed's generator before the box pose and the
    start are drawn: its evaluation episode n is not the heuristic's, and ``deployed`` starts the env there."""
    from vt_drake.closed_loop import build_closed_loop
    from vt_drake.policies.torch_policy import PolicyNetwork, make_torch_policy, save_policy

    save_policy(tmp_path / "policy.pt", None, PolicyNetwork(12), "state")
    env = PegInsertionEnv(scenario, max_steps=5, observation="state")

    def start(loop, context):  # the box's pose and the arm's positions
        plant = loop.station.plant.GetMyContextFromRoot(context)
        X_WH = loop.station.box.frame_H.CalcPoseInWorld(plant)
        return np.concatenate([X_WH.translation(), loop.station.plant.GetPositions(plant, loop.station.arm.instance)])

    starts = {}
    for name, policy in (("heuristic", "heuristic"), ("learned", make_torch_policy(tmp_path / "policy.pt", scenario))):
        loop = build_closed_loop(scenario, policy)
        context = loop.diagram.CreateDefaultContext()
        loop.reset(context, 11)
        starts[name] = start(loop, context)
    assert np.linalg.norm(starts["heuristic"][:2] - starts["learned"][:2]) > 1e-3  # another box pose
    for options, name in (({"episode_seed": 11}, "heuristic"), ({"episode_seed": 11, "deployed": True}, "learned")):
        env.reset(options=options)
        np.testing.assert_array_equal(start(env._loop, env._context), starts[name])


@pytest.mark.slow
def test_short_trpo_run_writes_its_outputs_and_evaluates(scenario, representation, tmp_path):
    import json

    from sb3_contrib import TRPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sims.evaluate import main as evaluate
    from sims.train_policy import main as train
    from vt_drake.policies.torch_policy import TorchPolicy
    from vt_drake.reporting import read_csv
    from vt_drake.rl.env import training_env
    from vt_drake.rl.run_state import load_model

    budget = {"episodes": 4, "max_steps": 16, "eval_every": 2, "eval_trials": 1, "n_steps": 32}
    flags = [f"--{name.replace('_', '-')}={value}" for name, value in budget.items()]
    train(["--representation", str(representation), "--out", str(tmp_path), *flags])
    assert budget.items() <= json.loads((tmp_path / "config.json").read_text()).items()  # the overrides ran
    curve = read_csv(tmp_path / "curve.csv")
    assert [row["episodes"] for row in curve] == [2, 4]
    assert all(
        0 <= row["normalized_reward_mean"] <= 1 and abs(sum(row[s] for s in OUTCOMES) - 1) < 1e-9 for row in curve
    )
    assert (tmp_path / "trpo.zip").exists() and (tmp_path / "curve.csv").exists()
    assert (tmp_path / "curve.png").stat().st_size > 5000
    # The exported actor (policy.pt, what TorchPolicy runs) is sb3's policy: same mean action, in metres.
    # (sb3's own loader reads the weights into a model built as training builds it; rl.run_state.)
    trained = TRPO("MlpPolicy", DummyVecEnv([lambda: training_env(True, checkpoint=str(representation))]))
    load_model(trained, tmp_path)
    network = TorchPolicy(tmp_path / "policy.pt", 0.05).network
    z = np.random.default_rng(0).normal(size=(5, 128)).astype(np.float32)
    expected = trained.predict(z, deterministic=True)[0] * scenario.control.max_action
    with torch.no_grad():
        mean = network(torch.from_numpy(z))[0].numpy()
    np.testing.assert_allclose(np.clip(mean, -0.01, 0.01), expected, rtol=1e-5, atol=1e-8)
    # A finished run moved elsewhere (into an ablation's folder) is recognised: nothing is retrained.
    import shutil

    moved = tmp_path / "moved"
    shutil.copytree(tmp_path, moved, ignore=shutil.ignore_patterns("moved"))
    before = (moved / "trpo.zip").stat().st_mtime_ns
    train(["--representation", str(representation), "--out", str(moved), *flags])
    assert (moved / "trpo.zip").stat().st_mtime_ns == before
    with pytest.raises(ValueError, match="n_steps"):  # but other settings are another run
        train(["--representation", str(representation), "--out", str(moved), *flags[:-1], "--n-steps=64"])
    elsewhere = tmp_path / "elsewhere" / "representation.pt"  # the same representation at another path
    elsewhere.parent.mkdir()
    shutil.copy(representation, elsewhere)
    train(["--representation", str(elsewhere), "--out", str(moved), *flags])
    assert (moved / "trpo.zip").stat().st_mtime_ns == before
    torch.manual_seed(1)
    save_checkpoint(elsewhere, MultimodalModel(), None, 0)  # another representation at that path
    with pytest.raises(ValueError, match="representation_sha256"):
        train(["--representation", str(elsewhere), "--out", str(moved), *flags])
    evaluate(["--policy", str(tmp_path / "policy.pt"), "--episodes", "2", "--max-steps", "8"])
    result = json.loads((tmp_path / "policy.evaluation-mean-2.json").read_text())
    assert sum(result[s] for s in OUTCOMES) == pytest.approx(1)
    assert [r["seed"] for r in result["per_episode"]] == [0, 1]  # every episode, with what it took
    assert all(r["outcome"] in OUTCOMES and len(r["peak_external_torque"]) == 7 for r in result["per_episode"])


def test_a_finished_run_remakes_its_missing_policy_file(tmp_path):
    """policy.pt is not committed for the ablation's and transfer's runs: a finished run remakes it, the
    same network and observation statistics, from trpo.zip and vecnormalize.npz."""
    from vt_drake.rl.trpo import TrpoConfig, train_policy

    config = TrpoConfig(
        observation="state",
        representation=None,
        out=str(tmp_path),
        normalize=True,
        episodes=2,
        max_steps=8,
        eval_every=1,
        eval_trials=1,
        n_steps=16,
    )
    train_policy(config, progress=False)
    saved = torch.load(tmp_path / "policy.pt", weights_only=True)["policy"]
    (tmp_path / "policy.pt").unlink()
    train_policy(config, progress=False)
    remade = torch.load(tmp_path / "policy.pt", weights_only=True)["policy"]
    assert saved.keys() == remade.keys() and saved["state"].keys() == remade["state"].keys()
    assert {k: v for k, v in saved.items() if k != "state"} == {k: v for k, v in remade.items() if k != "state"}
    assert all(torch.equal(saved["state"][k], remade["state"][k]) for k in saved["state"])
    assert not torch.equal(saved["state"]["obs_std"], torch.ones_like(saved["state"]["obs_std"]))  # normalised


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


@pytest.mark.slow
def test_ray_vector_env_matches_subprocess_for_the_same_seeds(scenario):
    from vt_drake.rl.env import make_vector_env

    actions = np.random.default_rng(0).uniform(-1, 1, (12, 2, 3)).astype(np.float32)
    runs = {}
    for backend in ("subprocess", "ray"):
        vector = make_vector_env(2, normalised=True, backend=backend, observation="state", max_steps=5)
        try:
            vector.seed(11)
            steps = [vector.reset()]
            for action in actions:  # two episode ends per env: terminal observations and resets
                observation, reward, done, info = vector.step(action)
                terminal = [i.get("terminal_observation", np.zeros(12)) for i in info]
                steps.append((observation, reward, done, np.array(terminal)))
            runs[backend] = steps
            assert vector.get_attr("max_steps") == [5, 5] and vector.env_is_wrapped(gym.Wrapper) == [True, True]
        finally:
            vector.close()
    np.testing.assert_array_equal(runs["ray"][0], runs["subprocess"][0])
    for ray_step, subprocess_step in zip(runs["ray"][1:], runs["subprocess"][1:], strict=True):
        for a, b in zip(ray_step, subprocess_step, strict=True):
            np.testing.assert_array_equal(a, b)
    assert sum(step[2].sum() for step in runs["ray"][1:]) == 4


def test_a_resumed_run_sees_the_episode_seeds_of_a_run_in_one_stage(tmp_path):
    """sb3 re-seeds the environments when it builds or loads a model; the episode seeds follow from each
    worker's count of finished episodes instead, so a run stopped after its first evaluation and resumed sees
    the same training episodes (worker, number, seed) as the same run in one stage, and no seed twice. A
    finished run continued to more episodes does too (its config.json then says how many); to fewer, it
    is refused."""
    import csv

    from vt_drake.rl.trpo import TrpoConfig, train_policy

    def config(out, episodes):
        return TrpoConfig(
            observation="state", representation=None, out=str(out), episodes=episodes, max_steps=4,
            eval_every=2, eval_trials=1, n_steps=4, envs=2,
        )  # fmt: skip

    def run(out, stages):  # stages: (episodes, max_minutes)
        for episodes, minutes in stages:
            train_policy(config(out, episodes), progress=False, max_minutes=minutes)
        with open(out / "training_episodes.csv") as f:
            return sorted((int(r["worker"]), int(r["episode"]), int(r["episode_seed"])) for r in csv.DictReader(f))

    whole = run(tmp_path / "one", [(6, None)])
    staged = run(tmp_path / "two", [(6, 0.0), (6, None)])
    continued = run(tmp_path / "three", [(2, None), (6, None)])
    assert len(whole) >= 6 and staged == whole and continued == whole
    assert len({seed for _, _, seed in whole}) == len(whole)
    assert json.loads((tmp_path / "three" / "config.json").read_text())["episodes"] == 6
    with pytest.raises(ValueError, match=r"other settings \(episodes\)"):
        train_policy(config(tmp_path / "three", 4), progress=False)


def test_gym_make_builds_the_registered_environment():
    """Importing the package registers vt_drake/PegInsertion-v0; gym.make passes PegInsertionEnv's arguments
    and the result passes Gymnasium's checker."""
    import vt_drake

    env = gym.make(vt_drake.ENV_ID, scenario="square", observation="state", max_steps=5)
    assert isinstance(env.unwrapped, PegInsertionEnv) and env.unwrapped.max_steps == 5
    check_env(env.unwrapped, skip_render_check=True)
    observation, _ = env.reset(seed=0)
    assert observation.shape == (12,)
    steps = [env.step(np.zeros(3, dtype=np.float32)) for _ in range(5)]
    assert [s[3] for s in steps] == [False] * 4 + [True]  # truncated at max_steps, by the env itself


def test_a_run_can_start_from_another_runs_policy(tmp_path):
    """init_from: the new run starts from the other run's policy, critic and normaliser (fine-tuning), under
    its own settings (here another reward), and counts its own episodes."""
    from vt_drake.rl.trpo import TrpoConfig, train_policy

    tiny = dict(observation="state", representation=None, normalize=True, episodes=2, max_steps=6, eval_every=2,
                eval_trials=1, n_steps=12)  # fmt: skip
    train_policy(TrpoConfig(out=str(tmp_path / "first"), **tiny), progress=False)
    config = TrpoConfig(
        out=str(tmp_path / "tuned"), init_from=str(tmp_path / "first"), reward={"speed_penalty": 50.0}, **tiny
    )
    train_policy(config, progress=False)

    def seen(run):  # observations the run's normaliser has counted
        with np.load(tmp_path / run / "vecnormalize.npz") as saved:
            return float(saved["obs_count"])

    assert seen("tuned") >= seen("first") + 10  # it went on from the first run's statistics
    assert json.loads((tmp_path / "tuned" / "progress.json").read_text())["episodes"] == 2
    assert "speed_penalty: 50.0" in (tmp_path / "tuned" / "scenario.yaml").read_text()
    with pytest.raises(FileNotFoundError, match="has no trpo.zip"):
        train_policy(dataclasses.replace(config, out=str(tmp_path / "other"), init_from=str(tmp_path)), progress=False)

    def statistics(run):
        with np.load(tmp_path / run / "vecnormalize.npz") as saved:
            return {key: saved[key] for key in ("obs_mean", "obs_var", "obs_count", "ret_count")}

    frozen = dataclasses.replace(config, out=str(tmp_path / "frozen"), freeze_observation_statistics=True)
    train_policy(frozen, progress=False)
    before, after = statistics("first"), statistics("frozen")
    for key in ("obs_mean", "obs_var", "obs_count"):  # the observations' statistics as loaded
        np.testing.assert_array_equal(after[key], before[key])
    assert after["ret_count"] >= before["ret_count"] + 10  # the returns' still run
    assert not np.array_equal(statistics("tuned")["obs_mean"], before["obs_mean"])  # unfrozen, they move


def test_the_heuristic_expert_drives_or_labels_the_same_actions(scenario):
    """expert="drives": the heuristic drives and info["expert_action"] is what it commanded; replayed as the
    actions of an env where it only labels (expert="labels", its target read from the station), the episode
    is the same and each label is the action that drove that step (within float rounding)."""
    drives = PegInsertionEnv(scenario, observation="state", max_steps=60, expert="drives", end_at_completion=True)
    observations, actions = [drives.reset(seed=3)[0]], []
    done = False
    while not done:
        observation, _, terminated, truncated, info = drives.step(np.full(3, 0.01))  # ignored: the expert drives
        observations.append(observation), actions.append(info["expert_action"])
        done = terminated or truncated
    assert info["outcome"] == "completed" and 20 < len(actions) < 60
    labels = PegInsertionEnv(scenario, observation="state", max_steps=60, expert="labels", end_at_completion=True)
    np.testing.assert_array_equal(labels.reset(seed=3)[0], observations[0])
    for k, action in enumerate(actions):
        observation, _, terminated, _, info = labels.step(action)
        np.testing.assert_allclose(observation, observations[k + 1], atol=1e-6)
        np.testing.assert_allclose(info["expert_action"], action, atol=1e-8)
    assert terminated and info["outcome"] == "completed"
    assert "expert_action" not in PegInsertionEnv(scenario, observation="state", max_steps=1).step(np.zeros(3))[4]
    with pytest.raises(ValueError, match="expert 'oracle'"):
        PegInsertionEnv(scenario, observation="state", expert="oracle")
    with pytest.raises(ValueError, match="expert_error needs an expert"):
        PegInsertionEnv(scenario, observation="state", expert_error=0.001)


def test_expert_error_draws_the_experts_belief_per_episode_from_the_seed(scenario):
    """expert_error: each reset draws the heuristic's belief error of the hole (std per axis) from the env's
    seed: the same seed, the same belief; another seed, another; without it the belief is exact."""
    env = PegInsertionEnv(scenario, observation="state", max_steps=1, expert="drives", expert_error=0.002)
    heuristic = env._loop.policy

    def belief(seed):
        env.reset(seed=seed)
        return heuristic.GetMyContextFromRoot(env._context).get_numeric_parameter(0).get_value().copy()

    first, again, other = belief(4), belief(4), belief(5)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other) and 0 < np.abs(first).max() < 0.01
    exact = PegInsertionEnv(scenario, observation="state", max_steps=1, expert="drives")
    exact.reset(seed=4)
    parameter = exact._loop.policy.GetMyContextFromRoot(exact._context).get_numeric_parameter(0).get_value()
    np.testing.assert_array_equal(parameter, [0.0, 0.0])


def test_a_teacher_on_the_heads_belief_acts_on_what_the_student_observes(scenario, tmp_path):
    """``expert_belief="head"``: the heuristic's believed hole is where the representation's hole head places
    it from the episode's first observation, the same estimate the student's observation carries."""
    from vt_drake.learning.model import ModelConfig
    from vt_drake.policies.heuristic import HeuristicPolicy

    path = tmp_path / "head.pt"
    torch.manual_seed(0)
    save_checkpoint(path, MultimodalModel(ModelConfig(hole_head=True)), None, 0)
    env = PegInsertionEnv(
        scenario, checkpoint=path, observation="representation_head", expert="drives", expert_belief="head"
    )
    observation, _ = env.reset(seed=3)
    z_size = env.encoder.config.z_dim
    p_WE = env.station_output("robot.ee_pose")[:3]
    p_WH_head = p_WE - observation[z_size : z_size + 3]  # the observation's p_WE − p_WH, the head's hole
    station = env._loop.station
    X_WH = station.box.frame_H.CalcPoseInWorld(station.plant.GetMyContextFromRoot(env._context))
    expected = (X_WH.rotation().inverse() @ (p_WH_head - X_WH.translation()))[:2]
    expert = env._expert[0]
    assert isinstance(expert, HeuristicPolicy)
    belief = expert.GetMyContextFromRoot(env._context).get_numeric_parameter(expert._belief).value()
    np.testing.assert_allclose(belief, expected, atol=1e-6)
    assert np.linalg.norm(belief) > 1e-4  # an untrained head is off: the belief is not the plant's hole
    with pytest.raises(ValueError, match="expert_belief needs an expert"):
        PegInsertionEnv(scenario, checkpoint=path, observation="representation_head", expert_belief="head")
    with pytest.raises(ValueError, match="needs a representation with a hole head"):
        PegInsertionEnv(scenario, observation="state", expert="drives", expert_belief="head")
