"""The transfer runner end to end on a tiny budget: its cells, what trains which policy, and resumption."""

import dataclasses
import json

import pytest
import torch

from vt_drake.experiments.transfer import TransferConfig, run_transfer
from vt_drake.learning.checkpoint import load_checkpoint, save_checkpoint
from vt_drake.learning.locator_training import LocatorTrainConfig
from vt_drake.learning.model import MultimodalModel
from vt_drake.learning.train import TrainConfig
from vt_drake.rl.trpo import TrpoConfig


@pytest.mark.slow
def test_transfer_trains_transfers_evaluates_and_resumes(collection, tmp_path):
    save_checkpoint(tmp_path / "carrier.pt", MultimodalModel(), None, 0)  # what a trained locator is saved in
    config = TransferConfig(
        out=str(tmp_path / "run"),
        source="triangular",
        targets=["square"],
        clearances=[0.002, 0.001],
        collections={"square": str(collection)},  # the triangle's is collected by the run
        collection_root=str(tmp_path / "collections"),
        collection_states=40,  # at least 4 episodes: a split with validation and test episodes
        collection_max_steps=10,
        representation=TrainConfig(epochs=1, max_batches=2, batch_size=8),
        policy=TrpoConfig(
            episodes=1, max_steps=8, eval_every=1, eval_trials=1, n_steps=16, observation="representation_located"
        ),
        locators={},  # each shape's locator is trained on its renders
        locator_training=LocatorTrainConfig(
            representation=str(tmp_path / "carrier.pt"),
            samples=40,
            validation=8,
            test=8,
            tip_low=(0.55, -0.05, 0.06),
            tip_high=(0.62, 0.05, 0.15),
            epochs=1,
            batch_size=16,
        ),
        evaluation_episodes=2,
        evaluation_max_steps=8,
    )
    assert run_transfer(config, progress=False, max_minutes=0) == []  # no stage starts after the deadline
    assert not (tmp_path / "collections").exists() and not (tmp_path / "run" / "triangular").exists()
    assert not (tmp_path / "run" / "locators").exists()
    rows = run_transfer(config, progress=False)
    cells = [(r["mode"], r["shape"], r["clearance_mm"], r["representation_of"], r["policy_trained_on"]) for r in rows]
    assert cells == [
        ("trained", "triangular", 2, "triangular", "triangular"),
        ("trained", "triangular", 1, "triangular", "triangular"),
        ("policy_transfer", "square", 2, "triangular", "triangular"),
        ("policy_transfer", "square", 1, "triangular", "triangular"),
        ("representation_transfer", "square", 2, "triangular", "square"),
        ("representation_transfer", "square", 1, "triangular", "square"),
        ("trained", "square", 2, "square", "square"),
        ("trained", "square", 1, "square", "square"),
    ]
    for row in rows:
        assert row["completed"] + row["inserted"] + row["touched"] + row["failed"] == pytest.approx(1)
        assert row["episodes"] == 2 and row["policy_episodes"] == 1 and row["policy_wall_s"] > 0
    run = tmp_path / "run"
    # Collected only the shape not given, of that shape alone; the collection's time is the trained rows'.
    manifest = (tmp_path / "collections" / "triangular" / "manifest.jsonl").read_text()
    assert '"triangular"' in manifest and '"square"' not in manifest
    assert rows[0]["collection_wall_s"] > 0 and rows[6]["collection_wall_s"] is None
    # Each shape's representation carries the locator trained on its own renders; a transfer, the source's.
    for shape in ("triangular", "square"):
        trained_on = json.loads((run / "locators" / shape / "locator.json").read_text())["config"]["scenario"]
        located = load_checkpoint(run / shape / "full" / "representation" / "located.pt")[0].locator
        expected = load_checkpoint(run / "locators" / shape / "representation.pt")[0].locator.state_dict()
        assert trained_on == shape and all(torch.equal(v, expected[k]) for k, v in located.state_dict().items())
    assert [r["locator_of"] for r in rows] == ["triangular"] * 6 + ["square"] * 2
    assert rows[0]["locator_wall_s"] > 0 and rows[6]["locator_wall_s"] > 0 and rows[2]["locator_wall_s"] is None
    # The representation transfer trained no representation: its policy reads the triangle's.
    policy = json.loads((run / "square-from-triangular" / "full" / "policy" / "config.json").read_text())
    assert policy["representation"].endswith("triangular/full/representation/located.pt")
    assert not (run / "square-from-triangular" / "full" / "representation").exists()
    assert rows[4]["representation_epochs"] is None and rows[4]["representation_wall_s"] is None
    assert load_checkpoint(run / "square" / "full" / "representation" / "last.pt")[0].config.modalities == "full"
    # Each policy trained on its shape's scenario; the other clearance is evaluated apart, the policy transfer
    # on the target's scenario.
    for folder, shape in (("triangular", "triangular"), ("square", "square"), ("square-from-triangular", "square")):
        assert f"shape: {shape}" in (run / folder / "full" / "policy" / "scenario.yaml").read_text()
    assert sorted(p.name for p in (run / "evaluations").iterdir()) == [
        "policy_transfer-square-1mm.json",
        "policy_transfer-square-2mm.json",
        "representation_transfer-square-1mm.json",
        "trained-square-1mm.json",
        "trained-triangular-1mm.json",
    ]
    for shape in ("triangular", "square"):  # a shape's own 2 mm cell is its training's evaluation, not run twice
        assert "evaluation_wall_s" not in json.loads((run / shape / "full" / "policy" / "evaluation.json").read_text())
    assert (run / "transfer.csv").read_text().count("\n") == 9 and (run / "transfer.png").stat().st_size > 5000
    done = {p: p.stat().st_mtime_ns for p in run.rglob("*") if p.suffix in (".pt", ".zip", ".json")}
    done.pop(run / "config.json")
    assert run_transfer(config, progress=False) == rows  # resumed: nothing retrained or re-evaluated
    assert all(p.stat().st_mtime_ns == t for p, t in done.items())
    # A fresh clone lacks the policy files (not committed): the source's is remade for the evaluations.
    (run / "triangular" / "full" / "policy" / "policy.pt").unlink()
    (run / "evaluations" / "policy_transfer-square-1mm.json").unlink()
    assert run_transfer(config, progress=False)[3]["mode"] == "policy_transfer"
    assert (run / "triangular" / "full" / "policy" / "policy.pt").exists()
    with pytest.raises(ValueError, match="clearances"):
        run_transfer(dataclasses.replace(config, clearances=[0.002]), progress=False)


def test_unknown_shapes_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="octagonal"):
        run_transfer(TransferConfig(out=str(tmp_path), targets=["octagonal"]), progress=False)
