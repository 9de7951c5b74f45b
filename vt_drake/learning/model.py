"""The self-supervised multimodal representation of spec.md section 4.

Inputs, in SI units as the station and the dataset give them: image
(B,3,128,128) in [0,1], F/T window (B,32,6) N and N·m in S, proprio (B,13)
[p_WE m, quaternion, v_WE m/s, ω_WE rad/s], next action (B,3) m in W. The
model standardises them itself: F/T and proprio per channel with the training
split's mean and std (buffers, set once by ``set_normalisation`` and saved in
the checkpoint, so the policy cannot pair a model with another's statistics),
the action (or the next ``contact_horizon`` actions, (B,H,3)) divided by ``action_scale``
(the scenario's per-step bound), so
that no input reaches the first layer a thousand times smaller than its
weights. Encoders: image, 6 stride-2 convolutions (FlowNet-like) + FC -> 128;
F/T, 5 causal stride-2 1-D convolutions -> 64; proprio, 2-layer MLP -> 32.
Fusion: concat (224) -> 2-layer MLP -> the 128-d representation z. Heads:
the action encoder (2-layer MLP on the next action) conditions the flow
decoder (6 upsampling layers with 4 skips from the image encoder -> flow
(B,2,128,128) in pixels) and the contact head (2-layer MLP on [z, action]);
the alignment head is a 2-layer MLP on z alone; with ``hole_head``, so is the hole head (xy, m,
W: a fourth objective, the hole where the robot's own insertions ended; a departure from the paper).

``encode()`` is deterministic (no sampling, eval-mode layers) and batch-size
independent: it is what the policy reads. Modality masking for the ablations
multiplies an encoder's output by 0, so a masked modality has no influence
at all (not even through biases).
"""

import dataclasses

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

PRESETS = {
    "full": (True, True),
    "no_vision": (False, True),
    "no_haptics": (True, False),
    "no_vision_no_haptics": (False, False),
}


@dataclasses.dataclass
class ModelConfig:
    modalities: str = "full"  # one of PRESETS
    z_dim: int = 128
    action_dim: int = 32  # width of the encoded action
    proprio_dim: int = 13
    ft_window: int = 32
    action_scale: float = 0.01  # m; actions are divided by it (the scenario's control.max_action)
    # Policy steps H of the contact objective: contact within the next H steps, under the next H actions
    # (labels.contact_within; the action encoder reads all H). 1: the paper's next-step contact.
    contact_horizon: int = 1
    # A fourth head, on z alone: the hole's xy (m, W), trained on labels the robot measured itself
    # (``TrainConfig.hole_locator``; a departure from the paper). Off: the paper's three objectives.
    hole_head: bool = False


class CausalConv1d(nn.Module):
    """Stride-s 1-D convolution padded on the left only, aligned so the last output ends at the newest sample.

    Output j sees inputs up to 2j + (k-1) - p (never later); with p = k - 1 - ((L - 1) mod s) the last
    output's window ends exactly at input L - 1. (The authors' code pads both sides and trims, which at
    stride 2 leaves the newest sample unseen.)
    """

    def __init__(self, in_channels, out_channels, kernel_size=3, stride=2):
        super().__init__()
        self.kernel_size, self.stride = kernel_size, stride
        self.conv = nn.Conv1d(in_channels, out_channels, kernel_size, stride)

    def forward(self, x):
        pad = self.kernel_size - 1 - (x.shape[-1] - 1) % self.stride
        return self.conv(F.pad(x, (pad, 0)))


def _mlp(sizes, last_activation=False):
    layers = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:], strict=True)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or last_activation:
            layers.append(nn.LeakyReLU(0.1))
    return nn.Sequential(*layers)


def _conv(a, b, k):
    return nn.Sequential(nn.Conv2d(a, b, k, stride=2, padding=k // 2), nn.LeakyReLU(0.1))


class ImageEncoder(nn.Module):
    """6 stride-2 convolutions 128 -> 2 px, then FC -> z; returns the skips at 32, 16, 8, 4 px."""

    channels = (16, 32, 64, 64, 128, 128)

    def __init__(self, z_dim):
        super().__init__()
        kernels = (7, 5, 5, 3, 3, 3)
        sizes = (3, *self.channels)
        self.convs = nn.ModuleList(_conv(a, b, k) for a, b, k in zip(sizes[:-1], sizes[1:], kernels, strict=True))
        self.fc = nn.Linear(self.channels[-1] * 2 * 2, z_dim)

    def forward(self, image):
        features, x = [], image
        for conv in self.convs:
            x = conv(x)
            features.append(x)
        return self.fc(x.flatten(1)), features[1:5]  # 32, 16, 8, 4 px


class ForceEncoder(nn.Module):
    """5 causal stride-2 convolutions over time: (B, 32, 6) -> (B, 64)."""

    def __init__(self, out_dim=64):
        super().__init__()
        sizes = (6, 16, 32, 64, 128, out_dim)
        self.convs = nn.ModuleList(CausalConv1d(a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True))

    def forward(self, ft):
        x = ft.transpose(1, 2)  # (B, 6, T)
        for i, conv in enumerate(self.convs):
            x = conv(x)
            if i < len(self.convs) - 1:
                x = F.leaky_relu(x, 0.1)
        return x[..., -1]  # the newest position: a summary of the whole causal window


class FlowDecoder(nn.Module):
    """[z, action] -> 2×2 map, then 6 ×2 upsampling layers to 128 px, with skips at 4, 8, 16 and 32 px."""

    def __init__(self, in_dim):
        super().__init__()
        self.project = nn.Linear(in_dim, 128 * 2 * 2)
        skip = {4: 128, 8: 64, 16: 64, 32: 32}  # image-encoder channels at those sizes
        ins = (128, 64 + skip[4], 64 + skip[8], 32 + skip[16], 32 + skip[32], 16)
        outs = (64, 64, 32, 32, 16, 16)
        self.ups = nn.ModuleList(nn.Conv2d(a, b, 3, padding=1) for a, b in zip(ins, outs, strict=True))
        self.out = nn.Conv2d(16, 2, 3, padding=1)

    def forward(self, code, skips):
        x = self.project(code).view(-1, 128, 2, 2)
        by_size = {s.shape[-1]: s for s in skips}
        for up in self.ups:
            x = F.leaky_relu(up(F.interpolate(x, scale_factor=2, mode="nearest")), 0.1)
            size = x.shape[-1]
            if size in by_size and size < 64:
                x = torch.cat([x, by_size[size]], dim=1)
        return self.out(x)


class MultimodalModel(nn.Module):
    def __init__(self, config: ModelConfig | None = None):
        super().__init__()
        config = config or ModelConfig()
        if config.modalities not in PRESETS:
            raise ValueError(f"modalities {config.modalities!r}: expected one of {sorted(PRESETS)}")
        self.config = config
        self.use_vision, self.use_haptics = PRESETS[config.modalities]
        self.image_encoder = ImageEncoder(config.z_dim)
        self.force_encoder = ForceEncoder(64)
        self.proprio_encoder = _mlp([config.proprio_dim, 64, 32])
        self.fusion = _mlp([config.z_dim + 64 + 32, 256, config.z_dim])
        if config.contact_horizon < 1:
            raise ValueError(f"contact_horizon {config.contact_horizon}: expected at least 1 policy step")
        self.action_encoder = _mlp([3 * config.contact_horizon, 32, config.action_dim])
        self.flow_decoder = FlowDecoder(config.z_dim + config.action_dim)
        self.contact_head = _mlp([config.z_dim + config.action_dim, 64, 1])
        self.alignment_head = _mlp([config.z_dim, 64, 1])
        if config.hole_head:
            self.hole_head = _mlp([config.z_dim, 64, 2])  # standardised by hole_mean, hole_std (buffers)
            self.register_buffer("hole_mean", torch.zeros(2))
            self.register_buffer("hole_std", torch.ones(2))
        self.register_buffer("ft_mean", torch.zeros(6))
        self.register_buffer("ft_std", torch.ones(6))
        self.register_buffer("proprio_mean", torch.zeros(config.proprio_dim))
        self.register_buffer("proprio_std", torch.ones(config.proprio_dim))
        self.locator = None  # a learning.locator.HoleLocator, when one is attached (vt-train-locator)

    def set_normalisation(self, statistics: dict) -> None:
        """Per-channel mean and std (keys ft_mean, ft_std, proprio_mean, proprio_std), from the training split."""
        for name in ("ft_mean", "ft_std", "proprio_mean", "proprio_std"):
            value = torch.as_tensor(statistics[name], dtype=torch.float32)
            if value.shape != getattr(self, name).shape:
                raise ValueError(
                    f"normalisation {name}: shape {tuple(value.shape)}, expected {tuple(getattr(self, name).shape)}"
                )
            getattr(self, name).copy_(value)

    def set_hole_labels(self, labels) -> None:
        """The hole head's standardisation: the training labels' (N, 2) mean and std per axis."""
        labels = torch.as_tensor(np.asarray(labels), dtype=torch.float32)
        self.hole_mean.copy_(labels.mean(0))
        self.hole_std.copy_(labels.std(0) + 1e-6)

    def locate_hole(self, z) -> torch.Tensor:
        """The hole head's xy (B, 2), m, W, from z (B, z_dim); only with ``ModelConfig.hole_head``."""
        return self.hole_head(z) * self.hole_std + self.hole_mean

    def _represent(self, image, ft, proprio):
        ft = (ft - self.ft_mean) / self.ft_std
        proprio = (proprio - self.proprio_mean) / self.proprio_std
        image_code, skips = self.image_encoder(image)
        if not self.use_vision:
            image_code, skips = image_code * 0, [s * 0 for s in skips]
        ft_code = self.force_encoder(ft) * (1.0 if self.use_haptics else 0.0)
        z = self.fusion(torch.cat([image_code, ft_code, self.proprio_encoder(proprio)], dim=1))
        return z, skips

    def forward(self, image, ft, proprio, action, flow_rows=None) -> dict:
        """Flow (B,2,128,128) px, contact and alignment logits (B,), the representation z.

        ``flow_rows`` (B,) bool: decode the flow of those rows only (the flow then has their count of
        rows): training learns flow on the aligned samples alone, and the decoder is most of the cost."""
        z, skips = self._represent(image, ft, proprio)
        actions = action.reshape(len(action), -1)  # (B,3), or (B,H,3) the next H actions
        conditioned = torch.cat([z, self.action_encoder(actions / self.config.action_scale)], dim=1)
        if flow_rows is None:
            flow = self.flow_decoder(conditioned, skips)
        else:
            flow = self.flow_decoder(conditioned[flow_rows], [s[flow_rows] for s in skips])
        hole = {"hole": self.locate_hole(z)} if self.config.hole_head else {}
        return {
            **hole,
            "z": z,
            "flow": flow,
            "contact": self.contact_head(conditioned).squeeze(1),
            "aligned": self.alignment_head(z).squeeze(1),
        }

    @torch.no_grad()
    def encode_observation(self, rgb, ft_window, ee_pose, ee_velocity) -> np.ndarray:
        """``encode`` of one observation as the station's ports give it: rgb (128,128,3) uint8, the F/T
        window (32·6 or 32×6, N and N·m), ee_pose (7) and ee_velocity (6); returns z (z_dim,) float32."""
        image = torch.from_numpy(np.ascontiguousarray(np.asarray(rgb).transpose(2, 0, 1))).float() / 255
        ft = torch.from_numpy(np.asarray(ft_window, dtype=np.float32).reshape(-1, 6))
        proprio = torch.from_numpy(np.concatenate([ee_pose, ee_velocity]).astype(np.float32))
        return self.encode(image[None], ft[None], proprio[None])[0].numpy()

    @torch.no_grad()
    def encode(self, image, ft, proprio) -> torch.Tensor:
        """The deterministic 128-d representation the policy uses."""
        was_training = self.training
        self.eval()
        z, _ = self._represent(image, ft, proprio)
        self.train(was_training)
        return z

    def parameter_counts(self) -> dict[str, int]:
        blocks = {
            "image_encoder": self.image_encoder,
            "force_encoder": self.force_encoder,
            "proprio_encoder": self.proprio_encoder,
            "fusion": self.fusion,
            "action_encoder": self.action_encoder,
            "flow_decoder": self.flow_decoder,
            "contact_head": self.contact_head,
            "alignment_head": self.alignment_head,
            **({"hole_head": self.hole_head} if self.config.hole_head else {}),
        }
        counts = {name: sum(p.numel() for p in block.parameters()) for name, block in blocks.items()}
        counts["encoders"] = sum(counts[k] for k in ("image_encoder", "force_encoder", "proprio_encoder", "fusion"))
        return counts
