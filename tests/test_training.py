"""The training view: split, samples, determinism, cache staleness, HDF5 export, pictures."""

import json
import os

import h5py
import numpy as np
import pytest

from vt_drake.dataset.hdf5 import export_hdf5
from vt_drake.dataset.manifest import read_manifest
from vt_drake.dataset.training import (
    NEGATIVE_FT_DIFFERENCE,
    STD_FLOOR,
    MultimodalDataset,
    build_cache,
    labelled_episode,
    make_loader,
    seed_epoch,
    split_episodes,
)
from vt_drake.dataset.visualize import flow_to_color, sample_figure
from vt_drake.recording.reader import open_log


def test_split_is_by_episode_seeded_and_disjoint():
    split = split_episodes(range(20), seed=3)
    assert split == split_episodes(range(20), seed=3)
    assert split != split_episodes(range(20), seed=4)
    parts = [set(split[name]) for name in ("train", "val", "test")]
    assert sum(map(len, parts)) == 20 and set.union(*parts) == set(range(20))
    assert not (parts[0] & parts[1] or parts[0] & parts[2] or parts[1] & parts[2])
    assert len(parts[0]) == 16 and len(parts[1]) == len(parts[2]) == 2


def test_samples_have_the_documented_shapes(collection):
    dataset = MultimodalDataset(collection, "train")
    sample = dataset[0]
    shapes = {k: tuple(v.shape) for k, v in sample.items()}
    assert shapes == {
        "image": (3, 128, 128),
        "ft": (32, 6),
        "proprio": (13,),
        "action": (3,),
        "flow": (2, 128, 128),
        "flow_mask": (128, 128),
        "contact": (),
        "contact_defined": (),
        "aligned": (),
    }
    assert 0 <= sample["image"].min() and sample["image"].max() <= 1
    splits = [
        set(np.unique(dataset._arrays["episode"][MultimodalDataset(collection, s).indices]))
        for s in ("train", "val", "test")
    ]
    assert not (splits[0] & splits[1] or splits[0] & splits[2] or splits[1] & splits[2])


def test_samples_are_deterministic_and_half_are_negatives(collection):
    """Cross-episode negatives always exist: half the samples (shifted ones need contact, below)."""
    a = MultimodalDataset(collection, "train", seed=1, negatives="cross_episode")
    b = MultimodalDataset(collection, "train", seed=1, negatives="cross_episode")
    for n in range(0, len(a), 7):
        for key in a[n]:
            assert (a[n][key] == b[n][key]).all()
    aligned = np.array([a[n]["aligned"].item() for n in range(len(a))])
    assert 0.3 < aligned.mean() < 0.7
    negative = int(np.flatnonzero(aligned == 0)[0])
    a.negative_share = 0.0  # the same index, aligned: the image is shared, the F/T window is not
    positive = a[negative]
    a.negative_share = 0.5
    assert (positive["image"] == a[negative]["image"]).all()
    assert not (positive["ft"] == a[negative]["ft"]).all()


def test_a_contact_horizon_gives_the_next_actions_and_contact_within_them(contact_episodes):
    """H = 4: the next 4 actions of the episode (its last one repeated past its end), contact on any of the
    next 4 steps' labels, defined where all 4 lie inside the episode; H = 1 is the next-step sample."""
    seen = {"defined": 0, "undefined": 0, "contact_later": 0}
    for split in ("train", "val", "test"):
        one = MultimodalDataset(contact_episodes, split, negative_share=0.0)
        four = MultimodalDataset(contact_episodes, split, negative_share=0.0, contact_horizon=4)
        _check_horizon_samples(one, four, seen)
    assert min(seen.values()) > 0, seen  # every case was met


def _check_horizon_samples(one, four, seen):
    arrays = one._arrays
    for n in range(len(one)):
        i = int(one.indices[n])
        last = int(one._episode_last[i])
        steps = np.minimum(np.arange(i, i + 4), last)
        sample = four[n]
        np.testing.assert_array_equal(sample["action"].numpy(), arrays["action"][steps])
        assert sample["contact"].item() == float(arrays["contact"][i : min(i + 4, last + 1)].any())
        assert sample["contact_defined"].item() == float(i + 3 <= last)
        assert one[n]["contact"].item() == float(arrays["contact"][i]) and one[n]["contact_defined"].item() == 1
        seen["defined" if i + 3 <= last else "undefined"] += 1
        seen["contact_later"] += int(sample["contact"].item() == 1 and not arrays["contact"][i])


def test_onset_samples_are_the_defined_aligned_ones_not_in_contact_now(contact_episodes):
    from vt_drake.learning.contact_baselines import onset_samples

    dataset = MultimodalDataset(contact_episodes, "train", negative_share=0.0, contact_horizon=4)
    expected = [
        (s["contact"].item(), s["proprio"].numpy(), s["action"].numpy().ravel())
        for s in (dataset[n] for n in range(len(dataset)))
        if s["contact_defined"].item() and np.linalg.norm(s["ft"][-1, :3].numpy()) <= 1.5
    ]
    train = onset_samples(contact_episodes, 4)["train"]
    assert len(train["label"]) == len(expected) and train["label"].any()
    np.testing.assert_array_equal(train["label"], [e[0] for e in expected])
    np.testing.assert_allclose(train["features"], [np.concatenate(e[1:]) for e in expected], rtol=1e-6)


def test_extra_features_reach_the_baselines_aligned_with_their_samples(contact_episodes):
    from vt_drake.dataset.training import build_cache, horizon_labels
    from vt_drake.learning.contact_baselines import contact_baselines

    cache = build_cache(contact_episodes)
    within, _ = horizon_labels(np.load(cache / "contact.npy"), np.load(cache / "episode.npy"), 4)
    # An oracle column, the label itself: the MLP scores every onset right only if each row meets its sample.
    oracle = contact_baselines(contact_episodes, 4, extra=within[:, None].astype(np.float32), kinds=("mlp",))
    for split in ("val", "test"):
        assert oracle[split]["mlp"]["onset_positives"] > 0
        assert oracle[split]["mlp"]["onset_f1"] == 1.0, split
    with pytest.raises(ValueError, match="extra features: 3 rows"):
        contact_baselines(contact_episodes, 4, extra=np.zeros((3, 1)), kinds=("mlp",))


def test_training_with_a_contact_horizon_scores_its_onsets_against_the_baselines(contact_episodes, tmp_path):
    import dataclasses

    from vt_drake.learning.model import ModelConfig
    from vt_drake.learning.train import TRAIN_PRESETS, train

    config = dataclasses.replace(
        TRAIN_PRESETS["quick"],
        collection=str(contact_episodes),
        out=str(tmp_path / "run"),
        model=ModelConfig(contact_horizon=4),
        epochs=1,
        max_batches=1,
        batch_size=8,
    )
    result = train(config, progress=False)
    test = MultimodalDataset(contact_episodes, "test", negative_share=0.0, contact_horizon=4)
    defined = sum(test[n]["contact_defined"].item() for n in range(len(test)))
    for split in ("val", "test"):
        baselines = result[split]["contact_onsets"]
        assert set(baselines) == {"model", "persistence", "logistic", "mlp"}
        positives = baselines["persistence"]["onset_positives"]
        assert positives == baselines["model"]["onset_positives"] > 0  # the same samples
        assert baselines["persistence"]["onset_f1"] == 0
        assert baselines["persistence"]["onset_accuracy"] == 1 - positives / baselines["persistence"]["onset_samples"]
    assert result["test"]["contact_onsets"]["logistic"]["onset_samples"] <= defined < len(test)


def test_the_logistic_baseline_learns_a_linear_rule():
    import torch

    from vt_drake.learning.contact_baselines import _fit

    x = torch.randn(2000, 5, generator=torch.Generator().manual_seed(0))
    y = (x[:, 0] - 0.5 * x[:, 3] > 0.3).float()
    for kind in ("logistic", "mlp"):
        with torch.no_grad():
            predicted = _fit(kind, x, y, seed=0)(x).squeeze(1) > 0
        assert (predicted == (y > 0.5)).float().mean() > 0.97, kind


def negatives_of(dataset):
    """(index, sample) of every negative of a dataset (seeded)."""
    return [(n, dataset[n]) for n in range(len(dataset)) if dataset[n]["aligned"].item() == 0]


def test_shifted_negatives_move_only_the_ft_window_within_the_episode(contact_episodes):
    dataset = MultimodalDataset(contact_episodes, "train", seed=2)
    aligned = MultimodalDataset(contact_episodes, "train", seed=2, negative_share=0.0)
    arrays = dataset._arrays
    negatives = negatives_of(dataset)
    assert negatives
    for n, sample in negatives:
        i = int(dataset.indices[n])
        positive = aligned[n]
        assert (sample["image"] == positive["image"]).all() and (sample["proprio"] == positive["proprio"]).all()
        # The F/T window is that of another step of the same episode, 5 to 40 steps away.
        same = np.flatnonzero((arrays["episode"] == arrays["episode"][i]) & (arrays["step"] != arrays["step"][i]))
        matches = [j for j in same if np.array_equal(arrays["ft"][j], sample["ft"].numpy())]
        assert matches and all(5 <= abs(int(arrays["step"][j]) - int(arrays["step"][i])) <= 40 for j in matches)
        # ...and it differs from the aligned window: a negative the F/T can reveal.
        assert np.abs(sample["ft"].numpy() - positive["ft"].numpy()).max() > NEGATIVE_FT_DIFFERENCE
    assert len(negatives) < 0.5 * len(dataset)  # free-space samples have none and stay aligned


def test_cross_episode_negatives_take_ft_and_proprio_from_another_episode_of_the_split(collection):
    dataset = MultimodalDataset(collection, "train", seed=2, negatives="cross_episode")
    arrays = dataset._arrays
    for n, sample in negatives_of(dataset):
        i = int(dataset.indices[n])
        split = dataset.indices[arrays["episode"][dataset.indices] != arrays["episode"][i]]
        assert any(np.array_equal(arrays["proprio"][j], sample["proprio"].numpy()) for j in split)
    with pytest.raises(ValueError, match="negatives 'random'"):
        MultimodalDataset(collection, "train", negatives="random")


def test_normalisation_comes_from_the_training_split(collection):
    """Samples stay in SI units; the stamp holds the training split's per-channel mean and floored std."""
    dataset = MultimodalDataset(collection, "train", negative_share=0.0)
    samples = [dataset[n] for n in range(len(dataset))]
    for name, width in (("ft", 6), ("proprio", 13)):
        values = np.stack([s[name].numpy() for s in samples]).reshape(-1, width).astype(np.float64)
        np.testing.assert_allclose(dataset.normalisation[f"{name}_mean"], values.mean(axis=0), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(
            dataset.normalisation[f"{name}_std"], np.maximum(values.std(axis=0), STD_FLOOR), rtol=1e-4
        )
    assert abs(np.stack([s["proprio"].numpy() for s in samples])[:, 2]).max() < 1.0  # metres, not standardised


def test_loader_batches(collection):
    batch = next(iter(make_loader(collection, "train", batch_size=8)))
    assert batch["image"].shape == (8, 3, 128, 128) and batch["flow"].shape == (8, 2, 128, 128)


def test_a_resumed_run_sees_the_same_samples_in_the_same_order(collection):
    """Epoch 1 of a run that did epoch 0 first equals epoch 1 of a run resumed at epoch 1."""

    def epoch(loader, index):
        seed_epoch(loader, index, seed=3)
        return np.concatenate([batch["proprio"].numpy() for batch in loader])

    uninterrupted = make_loader(collection, "train", batch_size=4, seed=3)
    first, second = epoch(uninterrupted, 0), epoch(uninterrupted, 1)
    resumed = epoch(make_loader(collection, "train", batch_size=4, seed=3), 1)
    np.testing.assert_array_equal(resumed, second)
    assert not np.array_equal(first, second)  # and the epochs do differ


def test_cache_is_rebuilt_when_a_log_changes(collection):
    cache = build_cache(collection)
    stamp = (cache / "stamp.json").read_text()
    assert build_cache(collection) == cache and (cache / "stamp.json").read_text() == stamp  # reused
    first = collection / read_manifest(collection)[0]["file"]
    os.utime(first, ns=(first.stat().st_atime_ns, first.stat().st_mtime_ns + 1))
    build_cache(collection)
    assert (cache / "stamp.json").read_text() != stamp


def test_a_log_whose_length_is_not_its_manifest_rows_is_named_and_no_cache_replaced(collection, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(collection, copy, ignore=shutil.ignore_patterns("cache*"))
    build_cache(copy)
    stamp = (copy / "cache" / "stamp.json").read_text()
    rows = read_manifest(copy)
    rows[1]["steps"] += 1
    (copy / "manifest.jsonl").write_text("".join(json.dumps(row) + "\n" for row in rows))
    with pytest.raises(ValueError, match=f"{rows[1]['file']}: .* labelled steps, but its manifest row says"):
        build_cache(copy, force=True)
    assert (copy / "cache" / "stamp.json").read_text() == stamp  # the cache already built is kept
    assert not list(copy.glob("cache.*"))  # and the half-built one removed


def test_processes_building_one_cache_at_once_each_get_the_whole_cache(collection, tmp_path):
    """Two ablation rows may build one collection's cache at once: each is built aside and moved in whole."""
    import concurrent.futures
    import multiprocessing
    import shutil

    copy = tmp_path / "collection"
    shutil.copytree(collection, copy, ignore=shutil.ignore_patterns("cache*"))
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(2, mp_context=context) as pool:
        built = list(pool.map(build_cache, [copy, copy]))
    assert built == [copy / "cache"] * 2 and sorted(p.name for p in copy.glob("cache*")) == ["cache"]
    expected = build_cache(collection)
    for name in ("episode", "ft", "image"):
        np.testing.assert_array_equal(np.load(copy / "cache" / f"{name}.npy"), np.load(expected / f"{name}.npy"))


@pytest.fixture(scope="module")
def long_episode(tmp_path_factory):
    """A collection of one random-policy episode of 110 policy steps (109 labelled: three 50-row files)."""
    from vt_drake.dataset.collect import collect

    folder = tmp_path_factory.mktemp("long")
    collect(folder, episodes=1, workers=1, shapes=["square"], random_share=1.0, max_steps=110, progress=False)
    return folder


def authors_sample(f, t):
    """What their loader's ``_get_single`` reads for index t of an open file (rows t and t + 1)."""
    return {
        "force_history": f["ee_forces_continuous"][t],
        "flow": f["optical_flow"][t],
        "action": f["action"][t + 1],
        "contact_next": f["contact"][t + 1].sum() > 0,
        "ee_yaw_next": f["proprio"][t + 1][:4],
    }


def test_hdf5_export_has_the_authors_layout_and_timing(long_episode, tmp_path):
    """Checked against the episode's MCAP log, through their loader's indexing and file naming; the
    predictive contact label (a key their loader ignores) against the episode's next-step labels."""
    paths = export_hdf5(long_episode, tmp_path, contact_horizon=5)
    row = read_manifest(long_episode)[0]
    stem = row["file"].removesuffix(".mcap")
    assert [p.name for p in paths] == [f"{stem}_{k}_1000.h5" for k in range(3)]
    log = open_log(long_episode / row["file"]).load_episode(0)
    labelled = labelled_episode(long_episode / row["file"])
    names = {p.name for p in paths}
    for k, start in enumerate([0, 50, 59]):  # the tail file holds the last 50 rows
        # Their name parsing and "unpaired" lookup: the prefix is ours, the partner file exists.
        prefix, number = paths[k].name[: -len("_1000.h5")].rsplit("_", 1)
        assert int(number) == k and any(n.startswith(prefix + "_") for n in names - {paths[k].name})
        with h5py.File(paths[k]) as f:
            assert {key: f[key].shape[0] for key in f} == dict.fromkeys(f, 50)  # exactly the rows they read
            for t in range(49):  # their __len__: 49 samples a file
                g = start + t  # the episode's step
                sample = authors_sample(f, t)
                # The F/T history ends at the image's time: its newest 32 samples are the window seen at g.
                np.testing.assert_allclose(sample["force_history"][-32:], log["ft"][g], rtol=1e-6, atol=1e-6)
                # flow[t] pairs with action[t + 1]: the action decided at g, which produced that flow.
                np.testing.assert_allclose(sample["flow"], labelled["flow"][g], rtol=1e-6)
                np.testing.assert_allclose(sample["action"][:3], log["action"][g], rtol=1e-6)
                assert sample["contact_next"] == bool(labelled["contact"][g])  # contact during g -> g + 1
                np.testing.assert_allclose(sample["ee_yaw_next"][:3], log["proprio"][g + 1][:3], rtol=1e-6)
            n = len(labelled["step"])
            expected = [
                float(labelled["contact"][g : g + 5].any()) if g + 5 <= n else -1.0 for g in range(start, start + 50)
            ]
            np.testing.assert_array_equal(f["contact_within_5"][:], expected)


def test_hdf5_export_drops_episodes_shorter_than_a_file(collection, tmp_path):
    assert export_hdf5(collection, tmp_path) == []  # the shared collection's episodes have < 50 steps


def test_colour_wheel_and_figure(collection, tmp_path):
    flow = np.zeros((4, 4, 2), dtype=np.float32)
    flow[0, 0] = [1, 0]
    flow[0, 1] = [-1, 0]
    colours = flow_to_color(flow)
    assert (colours[1, 1] == 255).all()  # no motion: white
    assert not (colours[0, 0] == colours[0, 1]).all()  # opposite directions, different hues
    row = read_manifest(collection)[0]
    labelled = labelled_episode(collection / row["file"])
    path = tmp_path / "sample.png"
    sample_figure({k: v[0] for k, v in labelled.items()}, path)
    assert path.stat().st_size > 10_000


def test_empty_collection_is_named(tmp_path):
    with pytest.raises(ValueError, match="no manifest rows"):
        build_cache(tmp_path)


def test_hole_labels_travel_with_their_sample_and_a_wrong_shape_is_named(collection):
    dataset = MultimodalDataset(collection, "train")
    states = len(dataset._arrays["episode"])
    labels = np.stack([np.arange(states), -np.arange(states)], axis=1).astype(np.float32) / 1000
    with_holes = MultimodalDataset(collection, "train", hole_labels=labels)
    for n in (0, len(with_holes) - 1):
        np.testing.assert_array_equal(with_holes[n]["hole"].numpy(), labels[with_holes.indices[n]])
        assert set(with_holes[n]) - set(dataset[n]) == {"hole"}
    with pytest.raises(ValueError, match=rf"hole labels: shape \({states - 1}, 2\), expected \({states}, 2\)"):
        MultimodalDataset(collection, "train", hole_labels=labels[1:])


def test_completion_by_kinematics_agrees_with_the_plant_and_labels_the_last_step_before_it(contact_episodes):
    """The hole labels' completion comes from the arm's kinematics (the tip's height against the box top),
    not the plant's stage; on these episodes it agrees with the plant's outcome in every episode, and the
    label is p_WE of the episode's last complete logged step (each episode ends at its completion)."""
    from vt_drake.dataset.manifest import read_manifest
    from vt_drake.dataset.training import build_cache, completion_labels, kinematic_completed
    from vt_drake.recording.reader import open_log

    episode = np.load(build_cache(contact_episodes) / "episode.npy")
    labels = completion_labels(contact_episodes, episode)
    outcomes = set()
    for row in read_manifest(contact_episodes):
        log = open_log(contact_episodes / row["file"])
        done = kinematic_completed(log)
        outcomes.add(row["outcome"])
        assert (done is not None) == (row["outcome"] == "completed"), row
        rows = episode == row["episode"]
        if done is None:
            assert np.isnan(labels[rows]).all()
        else:
            frames = log.load_episode(0)
            # After the last complete logged step (an action and the reward after it), before the next ends.
            assert frames["time"][-1] <= done < frames["time"][-1] + 2 * 0.05
            np.testing.assert_array_equal(
                labels[rows], np.broadcast_to(frames["proprio"][-1, :3].astype(np.float32), (rows.sum(), 3))
            )
    assert "completed" in outcomes and len(outcomes) > 1  # both cases are exercised
