"""The hole locator: spatial softmax in closed form, render-only samples against the scenario's draws, the
checkpoint round trip, and the located observations (by a locator, by the hole head) against their definitions."""

import dataclasses
import json

import numpy as np
import pytest
import torch
from pydrake.common import RandomGenerator
from pydrake.common.schema import UniformVector

from vt_drake.dataset.renders import render_samples
from vt_drake.learning.checkpoint import load_checkpoint, save_checkpoint
from vt_drake.learning.locator import HoleLocator, SpatialSoftmax, locate_all
from vt_drake.learning.locator_training import LocatorTrainConfig, check_locator, train_locator
from vt_drake.learning.model import ModelConfig, MultimodalModel
from vt_drake.policies.observation import hole_memory, observation_ports, observation_size, observe, z_size
from vt_drake.rl.env import PegInsertionEnv
from vt_drake.scenario import dump_scenario

LOW, HIGH = (0.55, -0.05, 0.06), (0.62, 0.05, 0.15)


def test_spatial_softmax_is_the_expected_pixel():
    maps = torch.full((1, 2, 5, 9), -1e3)
    maps[0, 0, 1, 6] = 0.0  # row 1 of 5, column 6 of 9
    maps[0, 1, 4, 0] = maps[0, 1, 4, 2] = 0.0  # two equal peaks: their mean
    x0, x1, y0, y1 = SpatialSoftmax()(maps)[0].tolist()
    assert (x0, y0) == pytest.approx((-1 + 2 * 6 / 8, -1 + 2 * 1 / 4))
    assert (x1, y1) == pytest.approx((-1 + 2 * 1 / 8, 1.0))


@pytest.fixture(scope="module")
def samples(scenario):
    return render_samples(dump_scenario(scenario), LOW, HIGH, 3, seed=7, workers=1)


def test_render_samples_place_the_hole_where_the_scenario_drew_the_box(scenario, samples):
    tip = UniformVector[3](min=LOW, max=HIGH)
    for k, seed in enumerate(range(7, 10)):
        generator = RandomGenerator(seed)  # sample_initial_state's draws: the box, then the tip
        np.testing.assert_allclose(samples["p_WH"][k, :2], scenario.box.position.Sample(generator), atol=1e-6)
        np.testing.assert_allclose(samples["p_WE"][k], tip.Sample(generator), atol=1e-4)  # the posture's IK
    np.testing.assert_allclose(samples["p_WH"][:, 2], samples["p_WH"][0, 2], atol=1e-6)  # the box rests on the table
    assert samples["image"].shape == (3, 128, 128, 3) and samples["image"].dtype == np.uint8
    assert np.abs(samples["image"][0].astype(int) - samples["image"][1]).max() > 50  # the box and arm moved


def _located_model(modalities="full"):
    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(modalities=modalities))
    model.locator = HoleLocator()
    model.locator.set_labels(np.array([[0.55, -0.08, 0.04], [0.65, 0.08, 0.04]], dtype=np.float32))
    return model


def test_a_locator_travels_in_the_representation_checkpoint(tmp_path, samples):
    save_checkpoint(tmp_path / "plain.pt", MultimodalModel(), None, 0)
    assert load_checkpoint(tmp_path / "plain.pt")[0].locator is None
    with pytest.raises(ValueError, match="vt-train-locator"):
        observation_ports("representation_located", load_checkpoint(tmp_path / "plain.pt")[0])
    model = _located_model()
    save_checkpoint(tmp_path / "located.pt", model, None, 3)
    again = load_checkpoint(tmp_path / "located.pt")[0]
    np.testing.assert_array_equal(again.locator.locate(samples["image"]), model.locator.locate(samples["image"]))
    np.testing.assert_allclose(model.locator.prior, [0.60, 0.0, 0.04], atol=1e-6)
    assert observation_size("representation_located", again) == 128 + 12


@pytest.mark.parametrize("modalities", ["full", "no_vision", "no_haptics"])
def test_located_observation_is_the_tip_from_the_located_hole(modalities, samples):
    model = _located_model(modalities)
    ft = np.arange(32 * 6, dtype=float)
    pose, velocity = np.array([0.6, 0.01, 0.1, 1, 0, 0, 0]), np.array([0.1, -0.2, 0.3, 0, 0, 0])
    values = {"camera.rgb": samples["image"][0], "ft.window": ft, "robot.ee_pose": pose, "robot.ee_velocity": velocity}
    observation = observe("representation_located", values, model)
    hole = model.locator.locate(samples["image"][:1])[0] if modalities != "no_vision" else model.locator.prior
    np.testing.assert_allclose(observation[128:131], pose[:3] - hole, atol=1e-7)  # float32
    np.testing.assert_allclose(observation[131:134], velocity[:3])
    np.testing.assert_array_equal(observation[134:], ft[-6:] * (modalities != "no_haptics"))
    assert ("camera.rgb" in observation_ports("representation_located", model)) == (modalities != "no_vision")
    alone = observe("located", values, model)  # the locator alone: the same without z
    assert observation_size("located", model) == 12
    np.testing.assert_array_equal(alone, observation[128:])


@pytest.mark.parametrize("modalities", ["full", "no_haptics"])
def test_head_observation_is_the_tip_from_the_hole_z_places_and_proprio_ft_adds_touch(modalities, samples):
    """representation_head: the located vector with the hole head's xy from z (height 0, W) in place of a
    locator; representation_proprio_ft: z + proprio + the newest F/T sample; touch masked as the encoder."""
    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(modalities=modalities, hole_head=True)).eval()
    model.set_hole_labels(np.array([[0.55, -0.08], [0.65, 0.08]]))
    ft = np.arange(32 * 6, dtype=float)
    pose, velocity = np.array([0.6, 0.01, 0.1, 1, 0, 0, 0]), np.array([0.1, -0.2, 0.3, 0.4, 0.5, 0.6])
    values = {"camera.rgb": samples["image"][0], "ft.window": ft, "robot.ee_pose": pose, "robot.ee_velocity": velocity}
    observation = observe("representation_head", values, model)
    z = model.encode_observation(values["camera.rgb"], ft, pose, velocity)
    hole = (model.hole_head(torch.from_numpy(z)[None]) * model.hole_std + model.hole_mean)[0].detach().numpy()
    assert observation_size("representation_head", model) == len(observation) == 128 + 12
    np.testing.assert_array_equal(observation[:128], z)
    np.testing.assert_allclose(observation[128:131], pose[:3] - [*hole, 0.0], atol=1e-7)  # float32
    np.testing.assert_allclose(observation[131:134], velocity[:3])
    touch = ft[-6:] * (modalities != "no_haptics")
    np.testing.assert_array_equal(observation[134:], touch)
    with_ft = observe("representation_proprio_ft", values, model)
    assert observation_size("representation_proprio_ft", model) == len(with_ft) == 128 + 19
    np.testing.assert_array_equal(with_ft[:141], observe("representation_proprio", values, model))
    np.testing.assert_array_equal(with_ft[141:], touch)
    led_target = pose[:3] + [0.001, -0.002, -0.003]
    led = observe("representation_head_lead", values | {"control.target": led_target}, model)
    assert observation_size("representation_head_lead", model) == len(led) == 128 + 15
    np.testing.assert_array_equal(led[:140], observation)
    np.testing.assert_allclose(led[140:], [0.001, -0.002, -0.003], atol=1e-7)  # the command's lead
    memory = hole_memory("representation_head_first_lead", model)  # the first observation's hole, held
    first = observe("representation_head_first_lead", values | {"control.target": led_target}, model, memory)
    np.testing.assert_array_equal(first, led)
    np.testing.assert_allclose(memory[0], hole, atol=1e-7)
    memory[0] = [0.61, 0.02]  # as if the episode's first observation had placed the hole there
    moved_pose = pose + [0.05, -0.03, -0.05, 0, 0, 0, 0]
    moved = values | {"camera.rgb": samples["image"][1], "robot.ee_pose": moved_pose, "control.target": led_target}
    later = observe("representation_head_first_lead", moved, model, memory)
    each = observe("representation_head_lead", moved, model)
    np.testing.assert_allclose(later[128:131], moved_pose[:3] - [0.61, 0.02, 0.0], atol=1e-7)  # the held hole
    np.testing.assert_array_equal(np.concatenate([later[:128], later[130:]]), np.concatenate([each[:128], each[130:]]))
    with pytest.raises(ValueError, match="needs the episode's memory"):
        observe("representation_head_first_lead", moved, model)
    searched = observe("representation_head_first_search", moved, model, memory)  # the target from the held hole
    assert observation_size("representation_head_first_search", model) == len(searched) == 128 + 17
    np.testing.assert_array_equal(searched[:143], later)
    target_from_hole = np.clip(led_target[:2] - [0.61, 0.02], -0.01, 0.01)
    np.testing.assert_allclose(searched[143:], target_from_hole, atol=1e-7)
    near = values | {"control.target": [0.612, 0.0185, 0.1], "robot.ee_pose": np.array([0.6, 0.01, 0.2, 1, 0, 0, 0])}
    np.testing.assert_allclose(
        observe("representation_head_first_search", near, model, memory)[143:], [0.002, -0.0015], atol=1e-7
    )
    alone = observe("head_first_search", moved, model, memory)  # the ablation's No z: the same without z
    assert observation_size("head_first_search", model) == len(alone) == 17
    assert (z_size("head_first_search", model), z_size("representation_head_first_search", model)) == (0, 128)
    np.testing.assert_array_equal(alone, searched[128:])
    for kind in ("representation_head", "representation_head_lead", "representation_head_first_lead"):
        with pytest.raises(ValueError, match="hole head"):
            observation_ports(kind, MultimodalModel())


@pytest.mark.parametrize(
    "kind",
    [
        "representation_head_lead",
        "representation_head_first_lead",
        "representation_head_first_search",
        "head_first_search",
    ],
)
def test_deployed_head_policy_with_the_lead_sees_what_the_env_sees(kind, scenario, tmp_path, features_alongside):
    """The deployed policy reads the generator's target through the diagram as the env reads the station's:
    its features at step k are the env's observation, the lead included (and the first step's hole, held in
    the policy's Context, for the first-hole kind)."""
    from pydrake.systems.analysis import Simulator

    from vt_drake.closed_loop import build_closed_loop
    from vt_drake.policies.torch_policy import PolicyNetwork, make_torch_policy, save_policy

    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(hole_head=True))
    save_checkpoint(tmp_path / "head.pt", model, None, 0)
    save_policy(tmp_path / "policy.pt", tmp_path / "head.pt", PolicyNetwork(observation_size(kind, model)), kind)
    loop = build_closed_loop(scenario, make_torch_policy(tmp_path / "policy.pt", scenario))
    simulator = Simulator(loop.diagram)
    loop.reset(simulator.get_mutable_context(), 7)
    simulator.Initialize()
    env = PegInsertionEnv(scenario, checkpoint=tmp_path / "head.pt", observation=kind)
    lead = z_size(kind, model) + 12  # where the lead starts: after z, the tip's offset, v_WE and F/T
    leads = [observation[lead : lead + 3] for observation in features_alongside(env, loop, simulator, 4)]
    assert np.abs(leads[-1]).max() > 1e-4  # the policy's actions moved the target away from the tip


def test_train_locator_writes_a_representation_the_env_reads(scenario, tmp_path):
    save_checkpoint(tmp_path / "representation.pt", MultimodalModel(), None, 0)
    config = LocatorTrainConfig(
        representation=str(tmp_path / "representation.pt"),
        out=str(tmp_path / "located"),
        samples=40,
        validation=8,
        test=8,
        tip_low=LOW,
        tip_high=HIGH,
        epochs=1,
        batch_size=16,
    )
    with pytest.raises(ValueError, match="less than one batch"):
        train_locator(dataclasses.replace(config, samples=20), progress=False)
    metrics = train_locator(config, progress=False)
    saved = json.loads((tmp_path / "located" / "locator.json").read_text())
    assert saved["samples"] == {"train": 32, "validation": 8, "test": 8} == metrics["samples"]
    assert saved["config"] == json.loads(json.dumps(dataclasses.asdict(config)))
    assert set(saved["test"]) == {"xy_median_mm", "xy_p90_mm", "n"}
    # vt-train-locator --check on the test split's seeds measures what training reported
    checked = check_locator(tmp_path / "located" / "representation.pt", "square", 8, 40, LOW, HIGH)
    assert {k: checked[k] for k in saved["test"]} == pytest.approx(saved["test"])
    assert checked["train_mean_baseline"] == pytest.approx(saved["test_train_mean_baseline"])
    assert len(checked["xy_mean_error_mm"]) == 2
    with pytest.raises(ValueError, match="no hole locator"):
        check_locator(tmp_path / "representation.pt", "square", 8, 40, LOW, HIGH)
    env = PegInsertionEnv(
        scenario, checkpoint=tmp_path / "located" / "representation.pt", observation="representation_located"
    )
    observation, _ = env.reset(seed=0)
    assert observation.shape == (140,)
    p_WE = env._port("robot.ee_pose")[:3]
    image = np.array(env._port("camera.rgb").data)
    np.testing.assert_allclose(observation[128:131], p_WE - env.encoder.locator.locate(image[None])[0], atol=1e-7)
    truth = p_WE - env._port("task.peg_in_hole")[:3]  # the hole (H ∥ W)
    assert abs(observation[130] - (p_WE - truth)[2]) < 1e-6  # the hole's height is the training samples'


def test_with_memory_the_hole_is_the_median_of_the_episodes_estimates(tmp_path, samples):
    """The memory is a load-time option: the file keeps its own (1), the loaded locator has the given one."""
    model = _located_model()
    save_checkpoint(tmp_path / "located.pt", model, None, 0)
    written = (tmp_path / "located.pt").read_bytes()
    model = load_checkpoint(tmp_path / "located.pt", locator_memory=3)[0]
    assert model.locator.config.memory == 3 and (tmp_path / "located.pt").read_bytes() == written
    assert load_checkpoint(tmp_path / "located.pt")[0].locator.config.memory == 1
    memory = hole_memory("representation_located", model)
    assert memory.shape == (3, 2) and np.isnan(memory).all()
    estimates = model.locator.locate(samples["image"])
    pose, ft = np.array([0.6, 0.0, 0.1, 1, 0, 0, 0]), np.zeros(32 * 6)
    for k, believed in enumerate([estimates[0], np.median(estimates[:2], 0), np.median(estimates, 0)]):
        values = {
            "camera.rgb": samples["image"][k],
            "ft.window": ft,
            "robot.ee_pose": pose,
            "robot.ee_velocity": pose[1:],
        }
        observation = observe("representation_located", values, model, memory)
        np.testing.assert_allclose(observation[128:130], pose[:2] - believed[:2], atol=1e-7)
    with pytest.raises(ValueError, match="at least 1"):
        load_checkpoint(tmp_path / "located.pt", locator_memory=0)
    save_checkpoint(tmp_path / "plain.pt", MultimodalModel(), None, 0)
    with pytest.raises(ValueError, match="has no hole locator"):
        load_checkpoint(tmp_path / "plain.pt", locator_memory=3)


def test_deployed_located_policy_with_memory_sees_what_the_env_sees(scenario, tmp_path, features_alongside):
    """TorchPolicy keeps the episode's hole estimates in its Context: its features at step k are the env's
    observation of the same station outputs, and a new episode starts with an empty memory."""
    from pydrake.systems.analysis import Simulator

    from vt_drake.closed_loop import build_closed_loop
    from vt_drake.policies.torch_policy import PolicyNetwork, make_torch_policy, save_policy

    save_checkpoint(tmp_path / "located.pt", _located_model(), None, 0)
    save_policy(tmp_path / "policy.pt", tmp_path / "located.pt", PolicyNetwork(140), "representation_located")
    loop = build_closed_loop(scenario, make_torch_policy(tmp_path / "policy.pt", scenario, locator_memory=3))
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    env = PegInsertionEnv(
        scenario, checkpoint=tmp_path / "located.pt", observation="representation_located", locator_memory=3
    )
    assert env.encoder.locator.config.memory == 3
    for episode in range(2):
        loop.reset(context, 7 + episode)
        simulator.Initialize()
        env._memory = hole_memory("representation_located", env.encoder)
        assert len(list(features_alongside(env, loop, simulator, 4))) == 4


def test_experience_labels_are_the_tip_where_an_episode_completed(contact_episodes):
    """Every frame of a completed episode carries the tip's logged position at its last step; the hole's
    centre to within the square's clearance (the plant's truth); frames of other episodes have none."""
    from vt_drake.dataset.manifest import read_manifest
    from vt_drake.learning.locator_training import experience_samples
    from vt_drake.recording.reader import open_log

    samples = experience_samples(contact_episodes)
    rows = {row["episode"]: row for row in read_manifest(contact_episodes)}
    completed = 0
    for part in samples.values():
        assert np.isnan(part["label"][~part["completed"]]).all()
        for episode in set(part["episode"][part["completed"]]):
            row = rows[int(episode)]
            assert row["outcome"] == "completed"
            tip = open_log(contact_episodes / row["file"]).load_episode(0)["proprio"][-1, :3]
            frames = part["episode"] == episode
            np.testing.assert_array_equal(
                part["label"][frames], np.broadcast_to(tip.astype(np.float32), (frames.sum(), 3))
            )
            assert np.abs(part["label"][frames, :2] - part["p_WH"][frames, :2]).max() < 0.002
            completed += 1
    assert completed == sum(row["outcome"] == "completed" for row in rows.values()) >= 1


def test_a_locator_trained_by_experience_is_measured_on_the_test_frames_beside_the_compared_one(
    contact_episodes, tmp_path, monkeypatch
):
    from vt_drake.learning import locator_training

    save_checkpoint(tmp_path / "representation.pt", MultimodalModel(), None, 0)
    compared = _located_model()
    save_checkpoint(tmp_path / "compared.pt", compared, None, 0)
    config = LocatorTrainConfig(
        representation=str(tmp_path / "representation.pt"),
        out=str(tmp_path / "experience"),
        collection=str(contact_episodes),
        compare=str(tmp_path / "compared.pt"),
        epochs=1,
        batch_size=16,
    )
    with pytest.raises(ValueError, match="0 validation frames of completed"):
        train_locator(config, progress=False)  # this collection's val episode did not complete
    samples = locator_training.experience_samples(contact_episodes)
    samples["val"] = samples["test"] = samples["train"]  # one completed episode in each split
    monkeypatch.setattr(locator_training, "experience_samples", lambda collection: samples)
    metrics = train_locator(config, progress=False)
    frames = len(samples["train"]["image"])
    assert metrics["samples"]["test"] == frames and metrics["test"]["n"] == metrics["test_compare"]["n"] == frames
    expected = locator_training.errors_mm(
        locator_training.locate_all(compared.locator, samples["test"]["image"]), samples["test"]["p_WH"]
    )
    assert metrics["test_compare"] == pytest.approx(expected)
    assert metrics["label_error"]["xy_median_mm"] < 2.0
    located = load_checkpoint(tmp_path / "experience" / "representation.pt")[0].locator
    completed = samples["train"]["completed"]
    np.testing.assert_allclose(located.prior[:2], samples["train"]["label"][completed, :2].mean(0), atol=1e-6)


def test_the_consistency_term_makes_the_estimates_of_one_episode_agree(contact_episodes):
    """Labels that follow the arm (the tip's own position) teach a locator to read the arm; the term (frames of
    one episode see one box) makes its estimates within each episode spread less, trained alike."""
    from vt_drake.learning.locator_training import experience_samples, fit_locator

    train = experience_samples(contact_episodes)["train"]
    config = LocatorTrainConfig(epochs=25, batch_size=16, lr=3e-3)

    def spread(weight):
        torch.manual_seed(0)
        locator = HoleLocator()
        locator.set_labels(train["p_WE"])
        pairs = (train["image"], train["episode"], weight) if weight else None
        check = (train["image"][:4], train["p_WE"][:4])
        fit_locator(locator, train["image"], train["p_WE"], *check, config, progress=False, consistency=pairs)
        located = locate_all(locator, train["image"])
        return np.mean([located[train["episode"] == e, :2].std(0).sum() for e in set(train["episode"])])

    without = spread(0.0)
    assert without > 0.002  # m: without the term the estimates follow the arm within an episode
    assert spread(10.0) < 0.5 * without


def test_experience_hole_labels_are_the_completion_or_the_episodes_median_estimate(contact_episodes, tmp_path):
    """The representation's hole labels: the tip where a completed episode completed (every frame of it); in
    any other episode, the median over its frames of the experience locator's estimates, one label for all."""
    from vt_drake.dataset.training import build_cache, completion_labels, experience_hole_labels

    model = _located_model()
    save_checkpoint(tmp_path / "located.pt", model, None, 0)
    labels = experience_hole_labels(contact_episodes, tmp_path / "located.pt")
    cache = build_cache(contact_episodes)
    episode = np.load(cache / "episode.npy")
    completed = completion_labels(contact_episodes, episode)
    located = locate_all(model.locator, np.load(cache / "image.npy"))
    assert labels.shape == (len(episode), 2)
    kinds = set()
    for number in np.unique(episode):
        rows = episode == number
        done = not np.isnan(completed[rows, 0]).any()
        kinds.add(done)
        expected = completed[rows, :2] if done else np.median(located[rows, :2], axis=0)
        np.testing.assert_allclose(labels[rows], np.broadcast_to(expected, (rows.sum(), 2)), atol=1e-7)
    assert kinds == {True, False}  # both rules are exercised
    save_checkpoint(tmp_path / "plain.pt", MultimodalModel(), None, 0)
    with pytest.raises(ValueError, match="no hole locator in it"):
        experience_hole_labels(contact_episodes, tmp_path / "plain.pt")
