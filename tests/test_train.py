"""A short training run end to end, and resuming it."""

import dataclasses
import json

import numpy as np
import pytest

from vt_drake.learning.checkpoint import load_checkpoint
from vt_drake.learning.train import TRAIN_PRESETS, f1_score, train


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
