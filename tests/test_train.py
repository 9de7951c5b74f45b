"""A short training run end to end, and resuming it."""

import dataclasses
import json

import numpy as np
import pytest

from vt_drake.learning.checkpoint import load_checkpoint, save_checkpoint
from vt_drake.learning.model import ModelConfig, MultimodalModel
from vt_drake.learning.train import HOLE_SCALE, TRAIN_PRESETS, LossWeights, f1_score, losses, train


def test_f1_score_closed_form():
    predicted = np.array([True, True, False, False, True])
    true = np.array([True, False, True, False, True])
    assert f1_score(predicted, true) == pytest.approx(2 * 2 / (2 * 2 + 1 + 1))  # tp 2, fp 1, fn 1
    assert f1_score(np.zeros(3, bool), np.zeros(3, bool)) == 0.0


def test_quick_training_runs_writes_outputs_and_resumes(collection, tmp_path):
    config = dataclasses.replace(
        TRAIN_PRESETS["quick"],
        collection=str(collection),
        out=str(tmp_path / "run"),
        epochs=2,
        max_batches=2,
        batch_size=8,
    )
    result = train(config, progress=False)
    for split in ("val", "test"):
        metrics = result[split]
        assert 0 <= metrics["contact_accuracy"] <= 1 and metrics["flow_epe_zero_baseline"] > 0
        assert 0 <= metrics["contact_persistence_accuracy"] <= 1 and 0 <= metrics["contact_persistence_f1"] <= 1
        assert 0 <= metrics["contact_onset_f1"] <= 1 and metrics["contact_onset_positives"] >= 0
    out = tmp_path / "run"
    assert (out / "curves.png").stat().st_size > 5000 and (out / "curves.csv").exists()
    assert (out / "flow_predictions.png").stat().st_size > 5000
    history = json.loads((out / "metrics.json").read_text())["history"]
    assert [h["epoch"] for h in history] == [1, 2]
    model, state = load_checkpoint(out / "last.pt")
    assert state["epoch"] == 2 and state["extra"]["dataset"]["episodes"] == 4
    train(dataclasses.replace(config, epochs=3), progress=False)  # resumes at epoch 3
    assert [h["epoch"] for h in json.loads((out / "metrics.json").read_text())["history"]] == [1, 2, 3]


def test_append_csv_adds_new_columns_without_shifting_cells(tmp_path):
    import csv

    from vt_drake.reporting import append_csv

    path = tmp_path / "rows.csv"
    append_csv(path, [{"a": 1, "b": 2}])
    append_csv(path, [{"a": 3, "b": 4, "c": 5}])  # a column the file lacks
    append_csv(path, [{"b": 6, "a": 7}])  # the columns in another order
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert rows == [{"a": "1", "b": "2", "c": ""}, {"a": "3", "b": "4", "c": "5"}, {"a": "7", "b": "6", "c": ""}]


def test_the_hole_term_is_the_mean_squared_error_in_its_unit_and_joins_the_weighted_total():
    import torch

    batch = {"aligned": torch.zeros(2), "hole": torch.tensor([[0.60, 0.01], [0.55, -0.02]])}
    out = {
        "aligned": torch.zeros(2),
        "flow": torch.zeros(0, 2, 4, 4),
        "contact": torch.zeros(2),
        "hole": batch["hole"] + torch.tensor([[0.003, 0.0], [0.0, -0.004]]),
    }
    total, parts = losses(out, batch, LossWeights(hole=2.0))
    expected = ((0.3**2) + (0.4**2)) / 4  # the mean over 2 samples x 2 axes, in HOLE_SCALE units
    assert HOLE_SCALE == 0.01 and parts["hole"] == pytest.approx(expected, rel=1e-5)
    assert float(total) == pytest.approx(parts["alignment"] + 2.0 * expected, rel=1e-5)
    assert "hole" not in losses({k: v for k, v in out.items() if k != "hole"}, batch, LossWeights())[1]


def test_training_with_a_hole_locator_gives_the_model_its_head_started_from_a_checkpoint(contact_episodes, tmp_path):
    """With hole_locator the model gets the hole head (standardised by the training labels) and its metrics the
    head's error; init starts it from another checkpoint's weights (of this collection's normalisation)."""
    import torch

    from vt_drake.dataset.training import MultimodalDataset, experience_hole_labels
    from vt_drake.learning.locator import HoleLocator

    torch.manual_seed(0)
    located = MultimodalModel()
    located.locator = HoleLocator()
    located.locator.set_labels(np.array([[0.55, -0.08, 0.04], [0.65, 0.08, 0.04]], dtype=np.float32))
    save_checkpoint(tmp_path / "located.pt", located, None, 0)
    start = MultimodalModel()
    start.set_normalisation(MultimodalDataset(contact_episodes, "train").normalisation)
    save_checkpoint(tmp_path / "start.pt", start, None, 0)
    config = dataclasses.replace(
        TRAIN_PRESETS["quick"],
        collection=str(contact_episodes),
        out=str(tmp_path / "run"),
        hole_locator=str(tmp_path / "located.pt"),
        init=str(tmp_path / "start.pt"),
        epochs=1,
        max_batches=1,
        batch_size=8,
        lr=1e-12,  # one step that moves nothing: the weights stay the init's
    )
    result = train(config, progress=False)
    assert result["val"]["hole_label_error_mm"] > 0 and result["test"]["hole_label_error_mm"] > 0
    model, state = load_checkpoint(tmp_path / "run" / "last.pt")
    assert model.config.hole_head and model.locator is None
    train_split = MultimodalDataset(contact_episodes, "train").indices
    labels = experience_hole_labels(contact_episodes, tmp_path / "located.pt")[train_split]
    np.testing.assert_allclose(model.hole_mean.numpy(), labels.mean(0), rtol=1e-5)
    for name, value in start.state_dict().items():
        torch.testing.assert_close(model.state_dict()[name], value, rtol=1e-6, atol=1e-6)
    assert "train_hole" in state["extra"]["history"][0]

    other = MultimodalModel()  # the default normalisation (zeros and ones): another collection's
    save_checkpoint(tmp_path / "other.pt", other, None, 0)
    with pytest.raises(ValueError, match="ft_mean is not this collection's"):
        train(dataclasses.replace(config, out=str(tmp_path / "again"), init=str(tmp_path / "other.pt")), progress=False)
    with pytest.raises(ValueError, match="model.hole_head"):
        train(dataclasses.replace(config, hole_locator="", model=ModelConfig(hole_head=True)), progress=False)
