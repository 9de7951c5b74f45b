"""The hole locator: a small CNN that reads where the hole is from the camera image (a departure from the paper).

Why: the paper's three self-supervised objectives do not ask z to place the
box, and ours does not (``vt-probe``: z places the hole no better than the
train mean), while the oracle needs the hole to about 3 mm to complete
(docs/policy.md). The box is a green square that moves over 10 × 16 cm of the
table, about 6 mm a pixel at this camera, so a spatial softmax (the expected
pixel of each of a few learned keypoint maps) places it below a pixel. The
locator is supervised by the plant's truth on render-only samples
(``dataset.renders``); it is attached to a representation checkpoint
(``MultimodalModel.locator``) and read by the ``representation_located``
observation, beside z.

Model: image (B,3,128,128) in [0,1] -> 5×5 stride-2 convolution -> two 3×3
convolutions -> ``keypoints`` maps of 64×64 -> spatial softmax (x, y of each,
in [-1, 1]) -> 2-layer MLP -> p_WH's x, y (m, W), standardised by the training
labels' mean and std (buffers, saved). ``prior`` is that mean: what a policy
without vision knows of the hole. About 8k parameters, 2 minutes an epoch of
22k images on one core.
"""

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


@dataclasses.dataclass
class LocatorConfig:
    width: int = 16  # channels of the convolutions
    keypoints: int = 8
    # Policy steps over which the located observation's hole is the median of the estimates (the box does
    # not move within an episode: an occluded frame is outvoted); 1: the current frame's alone.
    memory: int = 1


class SpatialSoftmax(nn.Module):
    """(B, C, H, W) maps -> (B, 2C): the expected x of each map's softmax, then the expected y, in [-1, 1]."""

    def forward(self, x):
        n, c, h, w = x.shape
        p = F.softmax(x.flatten(2), -1).view(n, c, h, w)
        xs, ys = torch.linspace(-1, 1, w, device=x.device), torch.linspace(-1, 1, h, device=x.device)
        return torch.cat([(p.sum(2) * xs).sum(-1), (p.sum(3) * ys).sum(-1)], 1)


class HoleLocator(nn.Module):
    def __init__(self, config: LocatorConfig | None = None):
        super().__init__()
        self.config = config = config or LocatorConfig()
        w = config.width
        self.net = nn.Sequential(
            nn.Conv2d(3, w, 5, 2, 2),
            nn.ReLU(),
            nn.Conv2d(w, w, 3, 1, 1),
            nn.ReLU(),
            nn.Conv2d(w, config.keypoints, 3, 1, 1),
            SpatialSoftmax(),
            nn.Linear(2 * config.keypoints, 64),
            nn.ReLU(),
            nn.Linear(64, 2),
        )
        self.register_buffer("label_mean", torch.zeros(2))
        self.register_buffer("label_std", torch.ones(2))
        self.register_buffer("hole_height", torch.zeros(()))  # m, z of the hole's top centre in W

    def set_labels(self, p_WH: np.ndarray) -> None:
        """Standardisation and hole height from the training labels (N, 3)."""
        self.label_mean.copy_(torch.as_tensor(p_WH[:, :2].mean(0)))
        self.label_std.copy_(torch.as_tensor(p_WH[:, :2].std(0) + 1e-6))
        self.hole_height.fill_(float(p_WH[:, 2].mean()))

    def forward(self, image):
        """The standardised xy (B, 2); ``locate`` gives metres."""
        return self.net(image)

    @property
    def prior(self) -> np.ndarray:
        """p_WH (3, m) with xy the training mean: where a policy without vision believes the hole is."""
        return np.array([*self.label_mean.numpy(), float(self.hole_height)], dtype=np.float32)

    @torch.no_grad()
    def locate(self, images) -> np.ndarray:
        """p_WH (N, 3), m, W, of uint8 images (N, 128, 128, 3); z is the hole height."""
        was_training = self.training
        self.eval()
        x = torch.from_numpy(np.ascontiguousarray(np.asarray(images).transpose(0, 3, 1, 2))).float() / 255
        xy = self(x) * self.label_std + self.label_mean
        self.train(was_training)
        height = torch.full((len(xy), 1), float(self.hole_height))
        return torch.cat([xy, height], 1).numpy()


@dataclasses.dataclass
class LocatorTrainConfig:
    representation: str = "models/pretrained/square-full/representation.pt"  # the checkpoint to attach to
    scenario: str = "square"
    out: str = "logs/locator"
    samples: int = 24000  # render-only training samples (the last ``validation`` of them validate)
    validation: int = 2000
    test: int = 3000  # render-only test samples, from seeds after the training ones
    # m, W: the tip's sampling box, the start box widened to every height down to just above the box top.
    tip_low: tuple[float, float, float] = (0.52, -0.12, 0.045)
    tip_high: tuple[float, float, float] = (0.68, 0.12, 0.21)
    epochs: int = 6
    batch_size: int = 64
    lr: float = 3e-3  # one-cycle peak
    seed: int = 0
    model: LocatorConfig = dataclasses.field(default_factory=LocatorConfig)


def errors_mm(predicted: np.ndarray, truth: np.ndarray) -> dict:
    """xy error statistics (mm) of p_WH predictions (N, ≥2) against the truth."""
    r = 1000 * np.hypot(*(np.asarray(predicted)[:, :2] - np.asarray(truth)[:, :2]).T)
    return {"xy_median_mm": float(np.median(r)), "xy_p90_mm": float(np.percentile(r, 90)), "n": len(r)}


def locate_all(locator, images, batch: int = 500) -> np.ndarray:
    """``locator.locate`` of many images (an array or a memory map), in batches."""
    return np.concatenate([locator.locate(images[s : s + batch]) for s in range(0, len(images), batch)])


def check_locator(checkpoint, scenario: str, count: int, seed: int, tip_low, tip_high) -> dict:
    """A trained locator's xy errors (mm) on ``count`` renders of ``scenario`` from ``seed`` on (the tip in
    [tip_low, tip_high], m, W): ``errors_mm``, the mean error (bias, x and y) and the train mean's errors."""
    from vt_drake.dataset.renders import render_samples
    from vt_drake.learning.train import load_checkpoint
    from vt_drake.scenario import dump_scenario, load_scenario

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
    from tqdm import tqdm

    from vt_drake.dataset.renders import render_samples
    from vt_drake.learning.train import load_checkpoint, save_checkpoint
    from vt_drake.scenario import dump_scenario, load_scenario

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
    from vt_drake.learning.train import load_checkpoint, save_checkpoint

    model, state = load_checkpoint(representation)
    model.locator = load_checkpoint(source)[0].locator
    if model.locator is None:
        raise ValueError(f"{source}: no hole locator to attach (vt-train-locator makes one)")
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out, model, None, state["epoch"], state.get("extra"))


def with_memory(checkpoint, memory: int, out) -> None:
    """Writes ``out``: the checkpoint (a representation's or a policy's) with its locator's ``memory`` set."""
    if memory < 1:
        raise ValueError(f"locator memory {memory}: expected at least 1 policy step")
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    if state.get("locator_config") is None:
        raise ValueError(f"{checkpoint}: no hole locator (vt-train-locator makes one)")
    state["locator_config"] = {**state["locator_config"], "memory": memory}
    torch.save(state, out)
