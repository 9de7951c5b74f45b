"""Training the hole locator (``learning.locator``) on render-only samples, checking it on another scenario's
renders, and attaching it to a representation checkpoint (``vt-train-locator``)."""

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


def train_locator(config: LocatorTrainConfig, progress: bool = True) -> dict:
    """Renders the samples, trains the locator, writes ``out/representation.pt`` (the representation with the
    locator attached) and ``out/locator.json`` (test errors beside the train mean's); returns the metrics."""

    if config.samples - config.validation < config.batch_size:
        raise ValueError(
            f"locator: samples - validation ({config.samples - config.validation}) leaves less than one batch"
            f" ({config.batch_size}) to train on"
        )
    out = Path(config.out)
    model, state = load_checkpoint(config.representation)
    scenario_yaml = dump_scenario(load_scenario(config.scenario))
    out.mkdir(parents=True, exist_ok=True)  # after the inputs are read: a bad one leaves no folder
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
    images = torch.from_numpy(train["image"][fit]).permute(0, 3, 1, 2)  # uint8, made float per batch
    labels = (torch.from_numpy(train["p_WH"][fit, :2]) - locator.label_mean) / locator.label_std
    steps = max(1, len(labels) // config.batch_size)  # (seeds that no posture reaches are skipped)
    optimiser = torch.optim.Adam(locator.parameters(), config.lr)
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, config.lr, total_steps=config.epochs * steps)
    rng, history = np.random.default_rng(config.seed), []
    for epoch in range(config.epochs):
        order = rng.permutation(len(labels))
        for step in tqdm(range(steps), desc=f"locator epoch {epoch + 1}", disable=not progress):
            i = torch.from_numpy(np.sort(order[step * config.batch_size : (step + 1) * config.batch_size]))
            loss = F.mse_loss(locator(images[i].float() / 255), labels[i])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
        validation = errors_mm(locate_all(locator, train["image"][fit.stop :]), train["p_WH"][fit.stop :])
        history.append({"epoch": epoch + 1, **validation})
    mean = np.broadcast_to(locator.prior, test["p_WH"].shape)
    metrics = {
        "test": errors_mm(locate_all(locator, test["image"]), test["p_WH"]),
        "test_train_mean_baseline": errors_mm(mean, test["p_WH"]),
        "validation_curve": history,
        "samples": {"train": fit.stop, "validation": config.validation, "test": len(test["image"])},
        "render_seconds": render_seconds,
        "train_seconds": time.perf_counter() - began - render_seconds,
        "config": dataclasses.asdict(config),
    }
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
