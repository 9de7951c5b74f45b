"""What a contact objective's onsets are worth: proprioception-only baselines, on a collection's cache.

The predictive objective (``labels.contact_within``) is only worth learning if predicting it needs
more than the robot's own state. Its metrics are taken where persistence cannot help, on the onset
samples (defined, time-aligned, not in contact now: the newest F/T sample of the window is below
``CONTACT_FORCE``), and compared with the strongest predictors that read no image and no F/T:

- persistence: "contact within H" = contact now; on the onset samples it predicts no contact
  (F1 0, accuracy the share of negatives);
- ``logistic``: logistic regression on the tip's proprio at t (p_WE, quaternion, v_WE, ω_WE) and
  the next H actions, standardised, fitted on the training split's onset samples;
- ``mlp``: a 2-layer MLP (64 units) on the same features.

Both learned baselines take the decision threshold that maximises F1 on the validation split, so
that the target (the model's onset F1 ≥ the strongest baseline's + 0.1) is against their best.
``extra``: features of every cache sample appended to the proprio (e.g. the plant's true p_HE, an
oracle that bounds what knowing the hole can add; or z), for ``benchmarks/contact_onset_ceiling.py``.
"""

import json

import numpy as np
import torch
from torch.nn import functional as F

from vt_drake.dataset.labels import CONTACT_FORCE
from vt_drake.dataset.training import build_cache, horizon_labels

BASELINES = ("logistic", "mlp")


def f1_score(predicted: np.ndarray, true: np.ndarray) -> float:
    """F1 of boolean predictions (0 when there is no positive at all)."""
    tp = np.sum(predicted & true)
    return float(2 * tp / max(2 * tp + np.sum(predicted & ~true) + np.sum(~predicted & true), 1))


def horizon_samples(collection, horizon: int, split_seed: int = 0, extra: np.ndarray | None = None) -> dict[str, dict]:
    """Per split, the samples whose contact within ``horizon`` steps is defined: features (N, 13 + 3H) the
    proprio and the next H actions (then ``extra``'s columns, (cache samples, k), when given), label (N,)
    bool, now (N,) bool in contact now (persistence's guess)."""
    cache = build_cache(collection, split_seed)
    info = json.loads((cache / "stamp.json").read_text())
    arrays = {name: np.load(cache / f"{name}.npy", mmap_mode="r") for name in ("ft", "proprio", "action", "contact")}
    episode = np.load(cache / "episode.npy")
    within, defined = horizon_labels(arrays["contact"], episode, horizon)
    now = np.linalg.norm(np.asarray(arrays["ft"][:, -1, :3]), axis=-1) > CONTACT_FORCE
    last = np.searchsorted(episode, episode, side="right") - 1
    index = np.minimum(np.arange(len(episode))[:, None] + np.arange(horizon), last[:, None])
    features = np.concatenate([arrays["proprio"], np.asarray(arrays["action"])[index].reshape(len(episode), -1)], 1)
    if extra is not None:
        if len(extra) != len(episode):
            raise ValueError(f"extra features: {len(extra)} rows for the cache's {len(episode)} samples")
        features = np.concatenate([features, np.asarray(extra, np.float32).reshape(len(episode), -1)], 1)
    out = {}
    for split, episodes in info["split"].items():
        keep = np.isin(episode, episodes) & defined
        out[split] = {"features": features[keep].astype(np.float32), "label": within[keep], "now": now[keep]}
    return out


def onset_samples(collection, horizon: int, split_seed: int = 0, extra: np.ndarray | None = None) -> dict[str, dict]:
    """Per split, the onset samples (see the module docstring): features (N, 13 + 3H [+ k]), label (N,) bool."""
    return {
        split: {"features": part["features"][~part["now"]], "label": part["label"][~part["now"]]}
        for split, part in horizon_samples(collection, horizon, split_seed, extra).items()
    }


def onset_scores(predicted: np.ndarray, label: np.ndarray) -> dict:
    return {
        "onset_f1": f1_score(predicted, label),
        "onset_accuracy": float(np.mean(predicted == label)),
        "onset_positives": int(label.sum()),
        "onset_samples": len(label),
    }


@torch.enable_grad()  # also when called under no_grad
def _fit(kind: str, x: torch.Tensor, y: torch.Tensor, seed: int):
    torch.manual_seed(seed)
    if kind == "logistic":
        model = torch.nn.Linear(x.shape[1], 1)
        optimiser = torch.optim.LBFGS(model.parameters(), max_iter=200, line_search_fn="strong_wolfe")

        def closure():
            optimiser.zero_grad()
            loss = F.binary_cross_entropy_with_logits(model(x).squeeze(1), y) + 1e-4 * model.weight.square().sum()
            loss.backward()
            return loss

        optimiser.step(closure)
        return model
    model = torch.nn.Sequential(
        torch.nn.Linear(x.shape[1], 64),
        torch.nn.ReLU(),
        torch.nn.Linear(64, 64),
        torch.nn.ReLU(),
        torch.nn.Linear(64, 1),
    )
    optimiser = torch.optim.Adam(model.parameters(), 3e-3)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(60):  # epochs of batches of 256
        for batch in torch.randperm(len(x), generator=generator).split(256):
            loss = F.binary_cross_entropy_with_logits(model(x[batch]).squeeze(1), y[batch])
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
    return model


def contact_baselines(
    collection, horizon: int, split_seed: int = 0, seed: int = 0, extra: np.ndarray | None = None, kinds=BASELINES
) -> dict:
    """{split: {"persistence": scores, kind: scores for each of ``kinds``}} for val and test (``onset_scores``),
    each learned baseline with its validation-chosen threshold (``threshold``, a probability)."""
    samples = onset_samples(collection, horizon, split_seed, extra)
    train = samples["train"]
    if not train["label"].any():
        raise ValueError(f"{collection}: no contact onset within {horizon} steps in the training split")
    mean, std = train["features"].mean(0), np.maximum(train["features"].std(0), 1e-6)

    def inputs(split):
        return torch.from_numpy((samples[split]["features"] - mean) / std)

    result = {
        split: {"persistence": onset_scores(np.zeros(len(samples[split]["label"]), bool), samples[split]["label"])}
        for split in ("val", "test")
    }
    for kind in kinds:
        model = _fit(kind, inputs("train"), torch.from_numpy(train["label"].astype(np.float32)), seed)
        with torch.no_grad():
            probability = {s: torch.sigmoid(model(inputs(s)).squeeze(1)).numpy() for s in ("val", "test")}
        thresholds = np.linspace(0.05, 0.95, 19)
        best = max(thresholds, key=lambda c: f1_score(probability["val"] > c, samples["val"]["label"]))
        for split in ("val", "test"):
            scores = onset_scores(probability[split] > best, samples[split]["label"])
            result[split][kind] = {**scores, "threshold": float(best)}
    return result
