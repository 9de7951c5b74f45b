"""The training view: split, samples, determinism, cache staleness, HDF5 export, pictures."""

import os

import h5py
import numpy as np
import pytest

from vt_drake.dataset.collect import read_manifest
from vt_drake.dataset.hdf5 import export_hdf5
from vt_drake.dataset.training import (
    STD_FLOOR,
    MultimodalDataset,
    build_cache,
    labelled_episode,
    make_loader,
    seed_epoch,
    split_episodes,
)
from vt_drake.dataset.visualize import flow_to_color, sample_figure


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
        "aligned": (),
    }
    assert 0 <= sample["image"].min() and sample["image"].max() <= 1
    splits = [
        set(np.unique(dataset._arrays["episode"][MultimodalDataset(collection, s).indices]))
        for s in ("train", "val", "test")
    ]
    assert not (splits[0] & splits[1] or splits[0] & splits[2] or splits[1] & splits[2])


def test_samples_are_deterministic_and_half_are_negatives(collection):
    a, b = MultimodalDataset(collection, "train", seed=1), MultimodalDataset(collection, "train", seed=1)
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


def test_hdf5_export_round_trip(collection, tmp_path):
    paths = export_hdf5(collection, tmp_path)
    row = sorted(read_manifest(collection), key=lambda r: r["episode"])[0]
    labelled = labelled_episode(collection / row["file"])
    first = tmp_path / f"{row['file'].removesuffix('.mcap')}_000.h5"
    assert first in paths
    with h5py.File(first) as f:
        n = len(labelled["step"])
        expected = {
            "image": ((n, 128, 128, 3), np.uint8),
            "depth_data": ((n, 128, 128, 1), np.float32),
            "optical_flow": ((n, 128, 128, 2), np.float32),
            "ee_forces_continuous": ((n, 50, 6), np.float32),
            "contact": ((n, 50), np.float32),
            "proprio": ((n, 8), np.float32),
            "action": ((n, 4), np.float32),
            "ee_pos": ((n, 3), np.float32),
            "ee_vel": ((n, 3), np.float32),
            "joint_pos": ((n, 7), np.float32),
            "joint_vel": ((n, 7), np.float32),
        }
        for key, (shape, dtype) in expected.items():
            assert f[key].shape == shape and f[key].dtype == dtype, key
        np.testing.assert_array_equal(f["image"][:], labelled["image"])
        np.testing.assert_allclose(f["optical_flow"][:], labelled["flow"], rtol=1e-6)
        np.testing.assert_allclose(f["ee_forces_continuous"][:], labelled["ft_next"], rtol=1e-6)
        np.testing.assert_allclose(f["action"][:, :3], labelled["action"], rtol=1e-6)
        np.testing.assert_allclose(f["proprio"][:, :3], labelled["proprio"][:, :3], rtol=1e-6)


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
