"""The ablation runner end to end on a tiny budget: table, figures, masked models, resumption."""

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from vt_drake.cluster import connect
from vt_drake.experiments.ablation import LABELS, AblationConfig, cells, run_ablation
from vt_drake.experiments.figures import outcomes_figure, training_curves_figure
from vt_drake.learning.checkpoint import load_checkpoint, save_checkpoint
from vt_drake.learning.locator import HoleLocator
from vt_drake.learning.model import MultimodalModel
from vt_drake.learning.train import TrainConfig
from vt_drake.reporting import read_csv
from vt_drake.rl.evaluation import t_interval
from vt_drake.rl.trpo import TrpoConfig


@pytest.mark.slow
def test_ablation_trains_evaluates_and_resumes(collection, tmp_path, monkeypatch):
    config = AblationConfig(
        collection=str(collection),
        out=str(tmp_path),
        modalities=["no_vision", "state"],  # a trained row (the masked model) and the oracle's; "full" trains alike
        representation=TrainConfig(epochs=1, max_batches=2, batch_size=8),
        policy=TrpoConfig(episodes=2, max_steps=8, eval_every=1, eval_trials=1, n_steps=16),
        evaluation_episodes=2,
        evaluation_max_steps=8,
    )
    rows = run_ablation(config, progress=False)
    assert [row["modalities"] for row in rows] == ["no_vision", "state"]
    stages = read_csv_rows(tmp_path / "stages.csv")  # a line per stage run, each row one task
    assert [(s["row"], s["stage"]) for s in sorted(stages, key=lambda s: (s["row"], float(s["began_s"])))] == [
        ("no_vision", "representation"),
        ("no_vision", "policy"),
        ("no_vision", "evaluation"),
        ("state", "policy"),
        ("state", "evaluation"),
    ]
    assert all(float(s["wall_s"]) > 0 and s["node"] and int(s["cpus"]) == 1 for s in stages)
    spans = {}
    for s in stages:
        began, wall = float(s["began_s"]), float(s["wall_s"])
        low, high = spans.get(s["row"], (began, began + wall))
        spans[s["row"]] = (min(low, began), max(high, began + wall))
    if connect() >= 2:  # two CPUs: the first two rows ran at once
        assert spans["no_vision"][0] < spans["state"][1] and spans["state"][0] < spans["no_vision"][1]
    for row in rows:
        assert row["completed"] + row["inserted"] + row["touched"] + row["failed"] == pytest.approx(1)
    assert [row["modalities"] for row in read_csv_rows(tmp_path / "ablation.csv")] == ["no_vision", "state"]
    assert not (tmp_path / "state" / "representation").exists()  # the oracle needs none
    for figure in ("training_curves.png", "outcomes.png"):
        assert (tmp_path / figure).stat().st_size > 5000
    model, _ = load_checkpoint(tmp_path / "no_vision" / "representation" / "last.pt")
    assert model.config.modalities == "no_vision" and not model.use_vision
    assert len(read_csv(tmp_path / "no_vision" / "policy" / "curve.csv")) == 2
    done = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if p.suffix in (".pt", ".zip", ".json")}
    done.pop(tmp_path / "config.json")
    assert run_ablation(config, progress=False) == rows  # resumed: nothing retrained or re-evaluated
    assert len(read_csv_rows(tmp_path / "stages.csv")) == len(stages)  # no task ran
    assert all(p.stat().st_mtime_ns == t for p, t in done.items())
    # A run of one row runs nothing of the others (rows are independent) and tables every cell of the folder.
    only = run_ablation(dataclasses.replace(config, modalities=["state"]), progress=False)
    assert only == rows and all(p.stat().st_mtime_ns == t for p, t in done.items())
    with pytest.raises(ValueError, match="evaluation_episodes"):  # never mixes budgets in one table
        run_ablation(dataclasses.replace(config, evaluation_episodes=3), progress=False)
    # A row may take a representation trained elsewhere: only its policy is trained. Inputs given relative
    # to the working directory are recorded as given, not as this machine's paths.
    monkeypatch.chdir(tmp_path)
    Path("shared").mkdir()
    shutil.copy(tmp_path / "no_vision" / "representation" / "last.pt", "shared/no_vision.pt")
    given = "shared/no_vision.pt"
    reuse = dataclasses.replace(
        config, out=str(tmp_path / "reuse"), modalities=["no_vision"], representations={"no_vision": given}
    )
    assert len(run_ablation(reuse, progress=False)) == 1
    assert not (tmp_path / "reuse" / "no_vision" / "representation").exists()
    policy_config = json.loads((tmp_path / "reuse" / "no_vision" / "policy" / "config.json").read_text())
    assert policy_config["representation"] == given
    wrong = dataclasses.replace(reuse, out=str(tmp_path / "bad"), modalities=["full"], representations={"full": given})
    with pytest.raises(ValueError, match="is a 'no_vision' representation"):
        run_ablation(wrong, progress=False)
    # With a locator, a trained row's policy reads its representation with that hole locator attached; a
    # given representation must carry one of its own.
    source = _checkpoint_with_a_locator(tmp_path / "locator.pt")
    located = dataclasses.replace(
        config,
        out=str(tmp_path / "located"),
        collection="data",
        modalities=["no_vision"],
        policy=dataclasses.replace(config.policy, observation="representation_located"),
        locator=str(source.relative_to(tmp_path)),
    )
    Path("data").symlink_to(collection)
    assert len(run_ablation(located, progress=False)) == 1
    row = tmp_path / "located" / "no_vision"  # no file of the row names this machine's paths
    assert not [p for p in row.rglob("*") if p.is_file() and str(tmp_path).encode() in p.read_bytes()]
    (attached, state), trained = (load_checkpoint(row / "representation" / n) for n in ("located.pt", "last.pt"))
    assert attached.config.modalities == "no_vision" and trained[0].locator is None
    assert json.loads(state["extra"]["config"])["collection"] == "data"
    expected = _LOCATOR.state_dict()
    assert all(torch.equal(value, expected[name]) for name, value in attached.locator.state_dict().items())
    policy_config = json.loads((tmp_path / "located" / "no_vision" / "policy" / "config.json").read_text())
    assert policy_config["representation"] == "no_vision/representation/located.pt"
    with_given = dataclasses.replace(located, out=str(tmp_path / "given"), representations={"no_vision": given})
    with pytest.raises(ValueError, match=r"representations\['no_vision'\]: .* has no hole locator"):
        run_ablation(with_given, progress=False)


_LOCATOR = HoleLocator()


def _checkpoint_with_a_locator(path):
    torch.manual_seed(1)
    model = MultimodalModel()
    model.locator = _LOCATOR
    save_checkpoint(path, model, None, 0)
    return path


@pytest.mark.slow
def test_a_failed_row_keeps_the_other_rows_work(tmp_path):
    """The rows needing a representation fail (a broken collection: its manifest is not JSON); the oracle's row
    still trains, is written, and the failure names the row after every row has returned. (A missing
    collection is refused before any row starts.)"""
    broken = tmp_path / "broken-collection"
    broken.mkdir()
    (broken / "manifest.jsonl").write_text("not a manifest row\n")
    with pytest.raises(FileNotFoundError, match="no manifest.jsonl"):
        run_ablation(AblationConfig(collection=str(tmp_path / "none"), out=str(tmp_path / "refused")), progress=False)
    assert not (tmp_path / "refused").exists()
    config = AblationConfig(
        collection=str(broken),
        out=str(tmp_path / "run"),
        modalities=["full", "state"],
        policy=TrpoConfig(episodes=1, max_steps=8, eval_every=1, eval_trials=1, n_steps=16),
        evaluation_episodes=1,
        evaluation_max_steps=8,
    )
    assert run_ablation(config, progress=False, max_minutes=0) == []  # past the deadline no row starts
    assert not (tmp_path / "run" / "full").exists() and not (tmp_path / "run" / "state").exists()
    with pytest.raises(RuntimeError, match="cells failed: full: "):
        run_ablation(config, progress=False)
    assert (tmp_path / "run" / "state" / "policy" / "evaluation.json").exists()
    assert [row["modalities"] for row in run_ablation(dataclasses.replace(config, modalities=["state"]))] == ["state"]


@pytest.mark.slow
def test_training_seeds_seed_sets_and_clearances_make_a_pooled_table(tmp_path):
    """The force-limit issue's form of the ablation, small: the oracle row cloned from the heuristic (no
    TRPO update) for two training seeds, each held out on two seed sets at the scenario's clearance and
    at 1 mm: a cell per seed, vt-evaluate's files per clearance, a line per cell and clearance and one per
    clearance pooled over the seeds (every episode once), the table (ablation.md) of the pooled lines, and a
    rerun that runs nothing."""
    config = AblationConfig(
        out=str(tmp_path),
        modalities=["state"],
        policy=TrpoConfig(
            representation=None, observation="state", episodes=0, demonstrations=1, clone_epochs=5, max_steps=20,
            eval_trials=1, n_steps=8, normalize=True,
        ),
        seeds={"state": [0, 1]},
        evaluation_episodes=1,
        evaluation_max_steps=20,
        evaluation_sets=2,
        clearances=[0.001],
    )  # fmt: skip
    lines = run_ablation(config, progress=False)
    assert [(line["seed"], line["clearance_mm"]) for line in lines] == [
        ("pooled", 2), ("pooled", 1), (0, 2), (1, 2), (0, 1), (1, 1)
    ]  # fmt: skip
    assert all(line["episodes"] == (4 if line["seed"] == "pooled" else 2) for line in lines)
    assert all(line["completed_l"] <= line["completed"] <= line["completed_h"] for line in lines)
    for seed in (0, 1):
        policy = tmp_path / f"state-seed{seed}" / "policy"
        assert json.loads((policy / "config.json").read_text())["seed"] == seed
        for name in ("policy.evaluation-mean-1", "policy.evaluation-mean-1-1mm"):
            pooled = json.loads((policy / f"{name}-pooled.json").read_text())
            assert [s["first_seed"] for s in pooled["sets"]] == [2000000, 3000000]
            assert (policy / f"{name}-seed3000000.json").exists()
    table = (tmp_path / "ablation.md").read_text().splitlines()  # a line per row and clearance, pooled
    assert len(table) == 4
    for text, line, mm in zip(table[2:], lines[:2], ("2 mm", "1 mm"), strict=True):
        cells = text.split(" | ")
        assert (
            cells[1] == mm
            and cells[2].startswith("0, 1 (")
            and cells[3].startswith(f"{round(line['completed'] * 4)}/4 (")
        )
        each = [other["completed"] for other in lines[2:] if other["clearance_mm"] == line["clearance_mm"]]
        assert (line["completed_seeds_l"], line["completed_seeds_h"]) == t_interval(each)  # over training seeds
        assert cells[4].startswith(f"{np.mean(each):.0%} (")
    stages = read_csv_rows(tmp_path / "stages.csv")
    assert sorted((s["row"], s["stage"]) for s in stages) == [
        (f"state-seed{seed}", stage) for seed in (0, 1) for stage in ("evaluation", "evaluation", "policy")
    ]
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*") if p.is_file()}
    assert run_ablation(config, progress=False) == lines
    # A run of one seed (what a queue of one cell a core runs) tables every cell of the folder, as before.
    assert run_ablation(dataclasses.replace(config, seeds={"state": [1]}), progress=False) == lines
    assert {p: p.stat().st_mtime_ns for p in before} == before


def read_csv_rows(path):
    import csv

    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_a_row_task_runs_torch_on_the_cpus_it_holds(tmp_path):
    """Ray reuses worker processes: a task before may have left torch at one thread."""
    import time

    from vt_drake.experiments.pipeline import _cell

    pipeline = cells(AblationConfig(out=str(tmp_path), policy=TrpoConfig(envs=2)))["full"][2]
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        files, stages, error = _cell(("full", pipeline, {}, {}, time.time(), time.time() - 1))  # past its deadline
        assert torch.get_num_threads() == 2 and (files, stages, error) == ({}, [], None)
    finally:
        torch.set_num_threads(threads)


def test_a_protocol_sets_the_evaluations_seed_sets_and_names(tmp_path):
    """``protocol: report``: every cell is held out on the protocol's three report sets (50 episodes, 500 steps
    each), at each clearance, in files named as ``vt-evaluate --protocol report`` names them; an evaluation
    setting beside a protocol is refused by name."""
    from vt_drake.rl.evaluation import PROTOCOLS

    config = AblationConfig(out=str(tmp_path), modalities=["state"], clearances=[0.001], protocol="report")
    evaluations = cells(config)["state"][2].evaluations
    report = PROTOCOLS["report"]
    assert [(e.name, e.clearance) for e in evaluations] == [
        ("policy.report-mean", None),
        ("policy.report-mean-1mm", 0.001),
    ]
    assert all(
        (e.seeds, e.episodes, e.max_steps) == (list(report.seeds), report.episodes, report.max_steps)
        for e in evaluations
    )
    with pytest.raises(ValueError, match="evaluation_seed"):
        run_ablation(dataclasses.replace(config, evaluation_seed=3 * 10**6), progress=False)
    with pytest.raises(ValueError, match="protocol"):
        run_ablation(dataclasses.replace(config, protocol="held_out"), progress=False)


def test_unknown_modalities_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="no_touch"):
        run_ablation(AblationConfig(out=str(tmp_path), modalities=["full", "no_touch"]), progress=False)


def test_episodes_to_a_completion_share():
    from vt_drake.experiments.ablation import first_reaching

    curve = [{"episodes": e, "completed": c} for e, c in [(50, 0.2), (100, 0.6), (150, 0.5)]]
    assert first_reaching(curve, 0.5) == 100 and first_reaching(curve, 0.2) == 50
    assert first_reaching(curve, 0.8) is None  # never reached


def test_figures_from_results(tmp_path):
    curve = [{"episodes": e, "normalized_reward_mean": 0.1 * e, "normalized_reward_std": 0.05} for e in (10, 20)]
    training_curves_figure({"full": curve, "no_haptics": curve[::-1]}, tmp_path / "curves.png", LABELS)
    rows = [
        {"modalities": "full", "completed": 0.8, "inserted": 0.1, "touched": 0.1, "failed": 0.0},
        {"modalities": "no_vision", "completed": 0.0, "inserted": 0.0, "touched": 0.5, "failed": 0.5},
    ]
    outcomes_figure(rows, tmp_path / "outcomes.png", ["Full", "No vision"])
    assert (tmp_path / "curves.png").stat().st_size > 5000 and (tmp_path / "outcomes.png").stat().st_size > 5000


def test_a_table_of_one_seed_set_a_cell_pools_each_row_over_its_training_seeds(tmp_path):
    """One evaluation set a cell (the safety preset's): each cell's line carries its 95 % interval, and the
    row's pooled line counts every episode of its seeds once."""
    from vt_drake.experiments.ablation import _pooled_lines
    from vt_drake.rl.evaluation import summarise

    config = AblationConfig(out=str(tmp_path), modalities=["state"], seeds={"state": [0, 1]}, clearances=[0.001])
    done = cells(config)
    for number, (_, _, pipeline) in enumerate(done.values()):
        for evaluation in pipeline.evaluations:
            outcomes = ["completed", "completed", "stopped"] if number else ["completed", "touched"]
            episodes = [
                {"seed": 2000000 + i, "outcome": o, "stage": "completed", "peak_contact_force": 10.0 * (i + 1),
                 "normalized_reward": 0.5, "saturation_share": 0.0,
                 "completion_steps": 40 if o == "completed" else None,
                 "stop": "joint 2: 61.0 N·m at 1.000 s" if o == "stopped" else None}
                for i, o in enumerate(outcomes)
            ]  # fmt: skip
            result = {**summarise([0.5] * len(outcomes), outcomes), "per_episode": episodes}
            result |= {"peak_contact_force_median": 0.0, "peak_contact_force_max": 0.0, "saturation_share": 0.0}
            folder = tmp_path / pipeline.policy.out
            folder.mkdir(parents=True, exist_ok=True)
            (folder / evaluation.file()).write_text(json.dumps(result))
    lines = _pooled_lines(config, done)
    assert [(line["seed"], line["clearance_mm"], line["episodes"]) for line in lines] == [
        ("pooled", 2, 5), ("pooled", 1, 5), (0, 2, 2), (1, 2, 3), (0, 1, 2), (1, 1, 3)
    ]  # fmt: skip
    pooled = lines[0]
    assert (pooled["completed"], pooled["stopped"]) == (pytest.approx(0.6), pytest.approx(0.2))
    assert pooled["completed_l"] < 0.6 < pooled["completed_h"] and pooled["sets_completed"] == "0.50/0.67"
    assert (tmp_path / "ablation.csv").exists() and (tmp_path / "outcomes.png").exists()
