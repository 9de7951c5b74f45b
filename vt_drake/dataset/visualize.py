"""Pictures of dataset samples: image | flow (colour wheel) | flow mask | F/T window | labels."""

import cv2
import numpy as np

from vt_drake.reporting import pyplot


def flow_to_color(flow: np.ndarray, max_magnitude: float | None = None) -> np.ndarray:
    """Colour-wheel encoding (as FlowNet and Middlebury): hue = direction, saturation = magnitude.

    Returns an RGB uint8 image; zero flow is white.
    """
    dx, dy = flow[..., 0].astype(np.float32), flow[..., 1].astype(np.float32)
    magnitude, angle = cv2.cartToPolar(dx, dy)
    scale = max_magnitude or max(float(magnitude.max()), 1e-6)
    hsv = np.zeros((*flow.shape[:2], 3), dtype=np.uint8)
    hsv[..., 0] = (angle * 90 / np.pi).astype(np.uint8)  # OpenCV hue is 0..180
    hsv[..., 1] = np.clip(255 * magnitude / scale, 0, 255).astype(np.uint8)
    hsv[..., 2] = 255
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


def sample_figure(sample: dict, path, title: str = "") -> None:
    """One row per sample dict (numpy arrays as in ``training.labelled_episode``)."""
    plt = pyplot()

    figure, axes = plt.subplots(1, 5, figsize=(17, 3.4))
    axes[0].imshow(sample["image"])
    axes[0].set_title("image t")
    axes[1].imshow(flow_to_color(sample["flow"]))
    magnitude = np.linalg.norm(sample["flow"][sample["flow_mask"]], axis=-1)
    axes[1].set_title(f"flow (max {magnitude.max() if magnitude.size else 0:.1f} px)")
    axes[2].imshow(sample["flow_mask"], cmap="gray")
    axes[2].set_title("moving pixels")
    for a in axes[:3]:
        a.axis("off")
    window = sample["ft"]
    for i, name in enumerate(["fx", "fy", "fz"]):
        axes[3].plot(np.arange(-len(window), 0), window[:, i], label=name)
    axes[3].set_title("F/T window (N), ms before t")
    axes[3].legend(fontsize=7)
    axes[4].axis("off")
    labels = [
        f"action Δx (mm): {np.round(1000 * sample['action'], 2).tolist()}",
        f"contact next step: {bool(sample['contact'])} (truth {bool(sample['contact_truth'])})",
        f"tip p_WE (m): {np.round(sample['proprio'][:3], 3).tolist()}",
    ]
    axes[4].text(0.0, 0.5, "\n".join(labels), fontsize=9, va="center")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=80)
    plt.close(figure)
