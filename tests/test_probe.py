"""Representation probes: the fits recover known maps; the targets line up with the cache's samples."""

import json

import numpy as np
import pytest

from vt_drake.learning.probe import logistic, mlp, ridge, tip_in_hole


def test_ridge_and_mlp_recover_a_map_and_beat_the_mean():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 10))
    weights = rng.normal(size=(10, 3))
    y = x @ weights + 0.01 * rng.normal(size=(600, 3))
    train, val, test = slice(0, 400), slice(400, 500), slice(500, 600)
    predicted, strength = ridge(x[train], y[train], x[val], y[val], x[test])
    assert strength <= 1e-2  # little noise: the val split picks weak regularisation
    assert np.sqrt(np.mean((predicted - y[test]) ** 2)) < 0.05
    curved = np.tanh(x[:, :3])  # nonlinear: an MLP does better than the mean
    nonlinear = mlp(x[train], curved[train], x[val], curved[val], x[test])
    assert np.mean((nonlinear - curved[test]) ** 2) < 0.3 * np.mean((curved[train].mean(0) - curved[test]) ** 2)
    # Pure noise targets: neither probe beats the train mean by much (the fits do not invent a signal).
    noise = rng.normal(size=(600, 3))
    predicted, _ = ridge(x[train], noise[train], x[val], noise[val], x[test])
    assert np.mean((predicted - noise[test]) ** 2) > 0.9 * np.mean(noise[test] ** 2)


def test_logistic_separates_a_linear_boundary():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(500, 4))
    y = x[:, 0] + 0.5 * x[:, 1] > 0
    probability = logistic(x[:400], y[:400], x[400:])
    assert np.mean((probability > 0.5) == y[400:]) > 0.95


def test_tip_in_hole_follows_the_cache_order(collection):
    from vt_drake.dataset.manifest import read_manifest
    from vt_drake.dataset.training import build_cache
    from vt_drake.recording.reader import open_log

    cache = build_cache(collection)
    episode, step = np.load(cache / "episode.npy"), np.load(cache / "step.npy")
    target = tip_in_hole(collection)
    assert target.shape == (len(episode), 3)
    row = max(read_manifest(collection), key=lambda r: r["episode"])  # the last episode: offsets add up
    logged = open_log(collection / row["file"]).load_episode(0)["peg_in_hole"][:, :3]
    mine = episode == row["episode"]
    np.testing.assert_array_equal(target[mine], logged[step[mine]])


def test_a_checkpoint_with_a_locator_adds_the_located_row(collection, tmp_path):
    import torch

    from vt_drake.dataset.training import build_cache
    from vt_drake.learning.checkpoint import save_checkpoint
    from vt_drake.learning.locator import HoleLocator
    from vt_drake.learning.model import MultimodalModel
    from vt_drake.learning.probe import run_probe

    torch.manual_seed(0)
    model = MultimodalModel()
    save_checkpoint(tmp_path / "plain.pt", model, None, 0)
    assert "located" not in run_probe(collection, tmp_path / "plain.pt")["tip_in_hole"]
    model.locator = HoleLocator()
    save_checkpoint(tmp_path / "located.pt", model, None, 0)
    result = run_probe(collection, tmp_path / "located.pt")["tip_in_hole"]
    cache = build_cache(collection)
    test = np.isin(np.load(cache / "episode.npy"), json.loads((cache / "stamp.json").read_text())["split"]["test"])
    hole = model.locator.locate(np.load(cache / "image.npy")[test])  # p̂_WH of each test image, in order
    p_HE = np.load(cache / "proprio.npy")[test, :3] - hole
    error = 1000 * np.hypot(*(p_HE - tip_in_hole(collection)[test])[:, :2].T)
    assert result["located"]["xy_median_mm"] == pytest.approx(float(np.median(error)), rel=1e-5)


def test_probes_on_fewer_positions_fit_on_that_many_training_episodes(collection, tmp_path):
    import torch

    from vt_drake.learning.checkpoint import save_checkpoint
    from vt_drake.learning.model import MultimodalModel
    from vt_drake.learning.probe import run_probe

    torch.manual_seed(0)
    save_checkpoint(tmp_path / "plain.pt", MultimodalModel(), None, 0)
    result = run_probe(collection, tmp_path / "plain.pt", positions=[1, 2])
    one, two = result["positions"]
    assert (one["positions"], two["positions"]) == (1, 2) and 0 < one["samples"] < two["samples"]
    assert two["samples"] == result["samples"]["train"]  # all of the training split's episodes
    assert two["z"] == pytest.approx(result["tip_in_hole"]["z"]["xy_median_mm"])  # the same fit, the same test
    assert two["train_mean"] == pytest.approx(result["tip_in_hole"]["train_mean"]["xy_median_mm"])
    assert two["hole z"] == pytest.approx(result["hole"]["z"]["xy_median_mm"])
    assert two["hole train_mean"] == pytest.approx(result["hole"]["train_mean"]["xy_median_mm"])
    with pytest.raises(ValueError, match="probe positions 3: the training split has 2 episodes"):
        run_probe(collection, tmp_path / "plain.pt", positions=[3])


def test_a_representation_with_a_hole_head_adds_its_row_against_the_plant_truth(collection, tmp_path):
    import torch

    from vt_drake.dataset.training import build_cache
    from vt_drake.learning.checkpoint import save_checkpoint
    from vt_drake.learning.model import ModelConfig, MultimodalModel
    from vt_drake.learning.probe import encode_all, run_probe

    torch.manual_seed(0)
    model = MultimodalModel(ModelConfig(hole_head=True))
    model.set_hole_labels(np.array([[0.55, -0.08], [0.65, 0.08]]))
    save_checkpoint(tmp_path / "head.pt", model, None, 0)
    result = run_probe(collection, tmp_path / "head.pt")["hole"]
    cache = build_cache(collection)
    test = np.isin(np.load(cache / "episode.npy"), json.loads((cache / "stamp.json").read_text())["split"]["test"])
    with torch.no_grad():
        head = model.hole_head(torch.from_numpy(encode_all(model, collection)[test])) * model.hole_std + model.hole_mean
    truth = np.load(cache / "proprio.npy")[test, :3] - tip_in_hole(collection)[test]  # p_WH = p_WE − p_HE
    error = 1000 * np.hypot(*(head.numpy() - truth[:, :2]).T)
    assert result["hole head"]["xy_median_mm"] == pytest.approx(float(np.median(error)), rel=1e-5)
