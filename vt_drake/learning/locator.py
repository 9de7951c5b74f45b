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


def errors_mm(predicted: np.ndarray, truth: np.ndarray) -> dict:
    """xy error statistics (mm) of p_WH predictions (N, ≥2) against the truth."""
    r = 1000 * np.hypot(*(np.asarray(predicted)[:, :2] - np.asarray(truth)[:, :2]).T)
    return {"xy_median_mm": float(np.median(r)), "xy_p90_mm": float(np.percentile(r, 90)), "n": len(r)}


def locate_all(locator, images, batch: int = 500) -> np.ndarray:
    """``locator.locate`` of many images (an array or a memory map), in batches."""
    return np.concatenate([locator.locate(images[s : s + batch]) for s in range(0, len(images), batch)])
