"""Training the hole locator (``learning.locator``) on render-only samples, or on a collection's logged frames
labelled by the robot's own experience; checking it on another scenario's renders; attaching it to a
representation checkpoint (``vt-train-locator``).

Labelled by experience (``collection`` set: the robot's own completed insertions): no render and no plant
truth in training.
The box does not move within an episode, so every frame of an episode that completed an insertion is
labelled with where the robot measured its tip when it completed (p_WE of the episode's last logged
step, one step before completion, from the arm's kinematics): xy the hole's centre to within the
clearance, z the tip's depth then (the located observation's height is relative to it). Episodes that
did not complete are not trained on. Trained on the collection's train split, validated on its val
split, and tested on every frame of its test split against the plant's truth of the hole (p_WE − p_HE,
H ∥ W), beside the ``compare`` checkpoint's locator (the render-trained one) on the same frames.
"""

import dataclasses
import json
import time
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from torch.nn import functional as F
from tqdm import tqdm

from vt_drake.dataset.renders import render_samples
from vt_drake.learning.checkpoint import load_checkpoint, save_checkpoint
from vt_drake.learning.locator import HoleLocator, LocatorConfig, errors_mm, locate_all
from vt_drake.run_config import COUNT, POSITIVE, SEED
from vt_drake.scenario import dump_scenario, load_scenario


@dataclasses.dataclass
class LocatorTrainConfig:
    representation: str = "models/pretrained/square-full/representation.pt"  # the checkpoint to attach to
    scenario: str = "square"
    out: str = "logs/locator"
    samples: int = 24000  # render-only training samples (the last ``validation`` of them validate)
    validation: int = 2000
    test: int = 3000  # render-only test samples, from seeds after the training ones
    # m, W: the tip's sampling box, the start box widened to every height down to just above the box top.
    tip_low: list[float] = dataclasses.field(default_factory=lambda: [0.52, -0.12, 0.045])
    tip_high: list[float] = dataclasses.field(default_factory=lambda: [0.68, 0.12, 0.21])
    epochs: int = 6
    batch_size: int = 64
    lr: float = 3e-3  # one-cycle peak
    seed: int = 0
    model: LocatorConfig = dataclasses.field(default_factory=LocatorConfig)
    # A vt-collect folder: train on its logged frames labelled by experience (the module docstring), not on
    # renders (samples, validation, test, tip_low, tip_high and scenario are then unused).
    collection: str = ""
    compare: str = "models/pretrained/square-full/representation.pt"  # its locator, on the same test frames
    # m: by experience, train only on frames whose tip (the robot's own p_WE) is at least this far (xy) from
    # the episode's label. An episode that completes converges on the hole, so the arm's place in the image
    # says where the hole is; trained on every frame, a locator reads the arm, not the box (docs/learning.md).
    min_tip_distance: float = 0.0
    # By experience: the weight of a self-supervised term on every training-split episode (any policy, any
    # outcome): two frames of one episode must locate the same hole (the box does not move within an
    # episode, the arm does), which a locator reading the arm's place violates. 0: off.
    consistency: float = 0.0

    LIMITS: ClassVar[dict] = {
        **dict.fromkeys(("samples", "validation", "test", "epochs", "batch_size"), COUNT),
        "lr": POSITIVE,
        "seed": SEED,
    }


def check_locator(checkpoint, scenario: str, count: int, seed: int, tip_low, tip_high) -> dict:
    """A trained locator's xy errors (mm) on ``count`` renders of ``scenario`` from ``seed`` on (the tip in
    [tip_low, tip_high], m, W): ``errors_mm``, the mean error (bias, x and y) and the train mean's errors."""
    locator = load_checkpoint(checkpoint)[0].locator
    if locator is None:
        raise ValueError(f"{checkpoint}: no hole locator (vt-train-locator makes one)")
    samples = render_samples(dump_scenario(load_scenario(scenario)), tip_low, tip_high, count, seed)
    predicted = locate_all(locator, samples["image"])
    bias = 1000 * (predicted[:, :2] - samples["p_WH"][:, :2]).mean(axis=0)
    return {
        **errors_mm(predicted, samples["p_WH"]),
        "xy_mean_error_mm": [float(b) for b in bias],
        "train_mean_baseline": errors_mm(np.broadcast_to(locator.prior, samples["p_WH"].shape), samples["p_WH"]),
    }


def experience_samples(collection, split_seed: int = 0) -> dict[str, dict]:
    """A collection's frames by split (its cache's): image (N,128,128,3) uint8, p_WH (N,3) the plant's truth
    (for testing), p_WE (N,3) the tip, episode (N,), policy (N,) the episode's, and ``label`` (N,3) the
    experience label (NaN in episodes that did not complete), with ``completed`` (N,) bool (see the module
    docstring)."""
    from vt_drake.dataset.manifest import read_manifest
    from vt_drake.dataset.training import build_cache, completion_labels
    from vt_drake.learning.probe import tip_in_hole

    folder = Path(collection)
    cache = build_cache(folder, split_seed)
    split = json.loads((cache / "stamp.json").read_text())["split"]
    episode = np.load(cache / "episode.npy")
    proprio = np.load(cache / "proprio.npy", mmap_mode="r")
    images = np.load(cache / "image.npy", mmap_mode="r")
    p_WH = proprio[:, :3] - tip_in_hole(folder)  # H ∥ W (the square scenario's box yaw is 0)
    label = completion_labels(folder, episode)
    policy = np.full(len(episode), "", object)
    for row in read_manifest(folder):
        policy[episode == row["episode"]] = row["policy"]
    out = {}
    for name, episodes in split.items():
        keep = np.isin(episode, episodes)
        out[name] = {
            "image": np.asarray(images[keep]),
            "p_WH": p_WH[keep],
            "p_WE": np.asarray(proprio[keep, :3]),
            "episode": episode[keep],
            "policy": policy[keep],
            "label": label[keep],
            "completed": ~np.isnan(label[keep, 0]),
        }
    return out


def fit_locator(
    locator, images, labels, validation_images, validation_labels, config, progress=True, consistency=None
) -> list:
    """Trains ``locator`` (its label statistics set) on uint8 ``images`` (N,128,128,3) and p_WH ``labels``
    (N,≥2, m); returns the validation curve (``errors_mm`` an epoch). ``consistency``: (images (M,128,128,3),
    episode (M,) contiguous, weight): each step adds weight × the squared difference of the locator's outputs
    on a batch of frame pairs from one episode each (the box does not move within an episode)."""
    images = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2)  # uint8, made float per batch
    labels = (torch.from_numpy(np.ascontiguousarray(labels[:, :2])) - locator.label_mean) / locator.label_std
    steps = max(1, len(labels) // config.batch_size)  # (seeds that no posture reaches are skipped)
    optimiser = torch.optim.Adam(locator.parameters(), config.lr)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.lr, total_steps=config.epochs * steps)
    rng, history = np.random.default_rng(config.seed), []
    if consistency is not None:
        pair_images, pair_episode, weight = consistency
        pair_images = torch.from_numpy(np.ascontiguousarray(pair_images)).permute(0, 3, 1, 2)
        first = np.searchsorted(pair_episode, pair_episode, side="left")
        count = np.searchsorted(pair_episode, pair_episode, side="right") - first
        pair_rng = np.random.default_rng([config.seed, 1])
    for epoch in range(config.epochs):
        order = rng.permutation(len(labels))
        for step in tqdm(range(steps), desc=f"locator epoch {epoch + 1}", disable=not progress):
            i = torch.from_numpy(np.sort(order[step * config.batch_size : (step + 1) * config.batch_size]))
            loss = F.mse_loss(locator(images[i].float() / 255), labels[i])
            if consistency is not None:
                a = pair_rng.integers(len(pair_episode), size=config.batch_size)
                b = first[a] + (pair_rng.random(len(a)) * count[a]).astype(int)  # a frame of a's episode
                both = locator(pair_images[np.concatenate([a, b])].float() / 255)
                loss = loss + weight * F.mse_loss(both[: len(a)], both[len(a) :])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
        validation = errors_mm(locate_all(locator, validation_images), validation_labels)
        history.append({"epoch": epoch + 1, **validation})
    return history


def _experience_metrics(config: LocatorTrainConfig, progress: bool) -> tuple:
    """(locator, metrics) trained by experience (the module docstring)."""
    began = time.perf_counter()
    samples = experience_samples(config.collection)
    train, val, test = samples["train"], samples["val"], samples["test"]

    def used(part):  # frames of completed episodes whose tip is far enough from the label
        distance = np.hypot(*(part["p_WE"][:, :2] - np.nan_to_num(part["label"][:, :2])).T)
        return part["completed"] & (distance >= config.min_tip_distance)

    fit, check = used(train), used(val)
    if fit.sum() < config.batch_size or not check.any():
        raise ValueError(
            f"{config.collection}: {int(fit.sum())} training and {int(check.sum())} validation frames of completed"
            f" episodes (tip ≥ {config.min_tip_distance} m from the label); the experience locator needs a batch"
            " and a validation frame"
        )
    torch.manual_seed(config.seed)
    locator = HoleLocator(config.model)
    locator.set_labels(train["label"][fit])
    pairs = (train["image"], train["episode"], config.consistency) if config.consistency else None
    history = fit_locator(
        locator,
        train["image"][fit],
        train["label"][fit],
        val["image"][check],
        val["label"][check],
        config,
        progress,
        pairs,
    )
    located = locate_all(locator, test["image"])
    metrics = {
        "test": errors_mm(located, test["p_WH"]),
        # The arm's place says where the hole is only in episodes that go there: random-policy frames tell.
        "test_by_policy": {
            policy: errors_mm(located[test["policy"] == policy], test["p_WH"][test["policy"] == policy])
            for policy in sorted(set(test["policy"]))
        },
        "test_train_mean_baseline": errors_mm(np.broadcast_to(locator.prior, test["p_WH"].shape), test["p_WH"]),
        "label_error": errors_mm(train["label"][fit], train["p_WH"][fit]),
        "validation_curve": history,
        "samples": {
            "train": int(fit.sum()),
            "validation": int(check.sum()),
            "test": len(test["image"]),
        },
        "episodes": {
            name: {
                "completed": len(np.unique(part["episode"][part["completed"]])),
                "all": len(np.unique(part["episode"])),
            }
            for name, part in samples.items()
        },
        "train_seconds": time.perf_counter() - began,
    }
    if config.compare:
        compared = load_checkpoint(config.compare)[0].locator
        if compared is None:
            raise ValueError(f"locator compare {config.compare}: no hole locator in it")
        metrics["test_compare"] = errors_mm(locate_all(compared, test["image"]), test["p_WH"])
    return locator, metrics


def _render_metrics(config: LocatorTrainConfig, progress: bool) -> tuple:
    """(locator, metrics) trained on render-only samples."""
    if config.samples - config.validation < config.batch_size:
        raise ValueError(
            f"locator: samples - validation ({config.samples - config.validation}) leaves less than one batch"
            f" ({config.batch_size}) to train on"
        )
    scenario_yaml = dump_scenario(load_scenario(config.scenario))
    began = time.perf_counter()
    train = render_samples(scenario_yaml, config.tip_low, config.tip_high, config.samples, config.seed * 10**7)
    test = render_samples(
        scenario_yaml, config.tip_low, config.tip_high, config.test, config.seed * 10**7 + config.samples
    )
    render_seconds = time.perf_counter() - began
    fit = slice(0, len(train["image"]) - config.validation)
    torch.manual_seed(config.seed)
    locator = HoleLocator(config.model)
    locator.set_labels(train["p_WH"][fit])
    history = fit_locator(
        locator,
        train["image"][fit],
        train["p_WH"][fit],
        train["image"][fit.stop :],
        train["p_WH"][fit.stop :],
        config,
        progress,
    )
    mean = np.broadcast_to(locator.prior, test["p_WH"].shape)
    return locator, {
        "test": errors_mm(locate_all(locator, test["image"]), test["p_WH"]),
        "test_train_mean_baseline": errors_mm(mean, test["p_WH"]),
        "validation_curve": history,
        "samples": {"train": fit.stop, "validation": config.validation, "test": len(test["image"])},
        "render_seconds": render_seconds,
        "train_seconds": time.perf_counter() - began - render_seconds,
    }


def train_locator(config: LocatorTrainConfig, progress: bool = True) -> dict:
    """Trains the locator (on renders, or by experience on ``config.collection``), writes ``out/representation.pt``
    (the representation with the locator attached) and ``out/locator.json`` (test errors beside the train
    mean's); returns the metrics."""
    model, state = load_checkpoint(config.representation)
    if config.collection:
        locator, metrics = _experience_metrics(config, progress)
    else:
        locator, metrics = _render_metrics(config, progress)
    metrics["config"] = dataclasses.asdict(config)
    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)  # after the inputs are read: a bad one leaves no folder
    model.locator = locator
    save_checkpoint(out / "representation.pt", model, None, state["epoch"], state.get("extra"))
    (out / "locator.json").write_text(json.dumps(metrics, indent=1))
    return metrics


def attach_locator(representation, source, out) -> None:
    """Writes ``out``: the ``representation`` checkpoint with the hole locator of the checkpoint ``source``."""
    model, state = load_checkpoint(representation)
    model.locator = load_checkpoint(source)[0].locator
    if model.locator is None:
        raise ValueError(f"{source}: no hole locator to attach (vt-train-locator makes one)")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, model, None, state["epoch"], state.get("extra"))
