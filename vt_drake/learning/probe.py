"""Representation probes: does z say where the hole is, and whether the peg touches?

Fits, on the train split of a collection, a ridge regression from an input to
the tip's position in the hole frame p_HE (the plant's ground truth, logged as
``/task/peg_in_hole``) and a small MLP regression (early-stopped on the
validation split), and a logistic regression to the ground-truth contact
of the next step (``contact_truth``); the ridge strength is chosen on the
validation split. Inputs: z (the frozen representation), proprio alone (13:
where the arm is, but not the box, whose position is random per episode),
and z beside proprio (what the ``representation_proprio`` policy sees).
Baselines on the same test split: the train mean of p_HE, and the majority
class for contact. Errors are in millimetres. A checkpoint with a hole locator
(``learning.locator``) adds the row ``located``: p_WE − p̂_WH of the test
images as the ``representation_located`` observation has it, nothing fitted
(H ∥ W: the box's yaw is the scenario's 0). ``positions``: the hole probes again with their
training split cut to that many episodes (box positions: the box is placed once an episode; a
seeded choice, the same test split), so that a table says what more positions buy. ``hole``: the
hole's place p_WH (= p_WE − p_HE) from z and from proprio, beside the train mean's (and the locator's, and
that of the representation's hole head, ``ModelConfig.hole_head``, when it has one: its xy only).
"""

import json
from pathlib import Path

import numpy as np
import torch

from vt_drake.dataset.manifest import read_manifest
from vt_drake.dataset.training import build_cache
from vt_drake.learning.checkpoint import load_checkpoint
from vt_drake.learning.contact_baselines import f1_score
from vt_drake.learning.locator import locate_all
from vt_drake.recording.reader import open_log

RIDGE = (1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0)


def tip_in_hole(collection) -> np.ndarray:
    """p_HE (m) of every cache sample, in the cache's order (episodes ascending, steps 0..N-2)."""
    folder = Path(collection)
    rows = sorted(read_manifest(folder), key=lambda r: r["episode"])
    cache = build_cache(folder)
    episode_of = np.load(cache / "episode.npy")
    positions = []
    for row in rows:
        count = int((episode_of == row["episode"]).sum())
        if count:
            positions.append(open_log(folder / row["file"]).load_episode(0)["peg_in_hole"][:count, :3])
    return np.concatenate(positions)


@torch.no_grad()
def encode_all(model, collection, batch: int = 256) -> np.ndarray:
    """z of every cache sample (aligned streams), in the cache's order."""
    cache = build_cache(collection)
    arrays = {name: np.load(cache / f"{name}.npy", mmap_mode="r") for name in ("image", "ft", "proprio")}
    model.eval()
    codes = []
    for start in range(0, len(arrays["ft"]), batch):
        part = slice(start, start + batch)
        image = torch.from_numpy(np.ascontiguousarray(arrays["image"][part].transpose(0, 3, 1, 2))).float() / 255
        ft, proprio = (torch.from_numpy(np.array(arrays[name][part])) for name in ("ft", "proprio"))
        codes.append(model.encode(image, ft, proprio).numpy())
    return np.concatenate(codes)


def _standardise(train, *others):
    mean, std = train.mean(axis=0), np.maximum(train.std(axis=0), 1e-8)
    return [(x - mean) / std for x in (train, *others)]


def ridge(train_x, train_y, val_x, val_y, test_x):
    """Predictions on test of the ridge fit whose strength (``RIDGE``) is best on val; (prediction, strength)."""
    tx, vx, sx = _standardise(train_x, val_x, test_x)
    tx, vx, sx = (np.hstack([x, np.ones((len(x), 1))]) for x in (tx, vx, sx))
    best = None
    for strength in RIDGE:
        weights = np.linalg.solve(tx.T @ tx + strength * len(tx) * np.eye(tx.shape[1]), tx.T @ train_y)
        error = np.mean((vx @ weights - val_y) ** 2)
        if best is None or error < best[0]:
            best = (error, strength, weights)
    return sx @ best[2], best[1]


def mlp(train_x, train_y, val_x, val_y, test_x, epochs: int = 400, seed: int = 0):
    """Test predictions of a small MLP regression (input -> 64 -> 64 -> output, Adam, full batch), the
    epoch kept being the one best on val (early stopping)."""
    torch.manual_seed(seed)
    tx, vx, sx = (torch.from_numpy(x).float() for x in _standardise(train_x, val_x, test_x))
    mean, std = train_y.mean(axis=0), train_y.std(axis=0)
    ty, vy = (torch.from_numpy((y - mean) / std).float() for y in (train_y, val_y))
    net = torch.nn.Sequential(
        torch.nn.Linear(tx.shape[1], 64),
        torch.nn.ReLU(),
        torch.nn.Linear(64, 64),
        torch.nn.ReLU(),
        torch.nn.Linear(64, ty.shape[1]),
    )
    optimiser = torch.optim.Adam(net.parameters(), lr=3e-3, weight_decay=1e-4)
    best = (float("inf"), None)
    for _ in range(epochs):
        optimiser.zero_grad()
        loss = torch.nn.functional.mse_loss(net(tx), ty)
        loss.backward()
        optimiser.step()
        with torch.no_grad():
            error = float(torch.nn.functional.mse_loss(net(vx), vy))
            if error < best[0]:
                best = (error, net(sx).numpy() * std + mean)
    return best[1]


def logistic(train_x, train_y, test_x, steps: int = 200):
    """Test-split probabilities of an L2-regularised logistic regression (L-BFGS)."""
    tx, sx = (torch.from_numpy(x).float() for x in _standardise(train_x, test_x))
    y = torch.from_numpy(train_y.astype(np.float32))
    linear = torch.nn.Linear(tx.shape[1], 1)
    optimiser = torch.optim.LBFGS(linear.parameters(), max_iter=steps)

    def closure():
        optimiser.zero_grad()
        loss = torch.nn.functional.binary_cross_entropy_with_logits(linear(tx)[:, 0], y)
        loss = loss + 1e-4 * linear.weight.square().sum()
        loss.backward()
        return loss

    optimiser.step(closure)
    with torch.no_grad():
        return torch.sigmoid(linear(sx)[:, 0]).numpy()


def _position_errors(predicted, truth) -> dict:
    error = (predicted - truth) * 1000
    return {
        "rmse_mm": [float(v) for v in np.sqrt(np.mean(error**2, axis=0))],
        "xy_median_mm": float(np.median(np.hypot(error[:, 0], error[:, 1]))),
        "xy_p90_mm": float(np.percentile(np.hypot(error[:, 0], error[:, 1]), 90)),
    }


def run_probe(collection, checkpoint, positions=()) -> dict:
    """The probes' test-split errors (see the module docstring)."""
    model, _ = load_checkpoint(checkpoint)
    cache = build_cache(collection)
    split = json.loads((cache / "stamp.json").read_text())["split"]
    episode_of = np.load(cache / "episode.npy")
    masks = {name: np.isin(episode_of, split[name]) for name in ("train", "val", "test")}
    target = tip_in_hole(collection)
    contact = np.load(cache / "contact_truth.npy")
    z = encode_all(model, collection)
    proprio = np.load(cache / "proprio.npy").astype(np.float64)
    inputs = {"z": z.astype(np.float64), "proprio": proprio, "z+proprio": np.hstack([z, proprio])}
    train, val, test = masks["train"], masks["val"], masks["test"]
    result = {
        "samples": {name: int(mask.sum()) for name, mask in masks.items()},
        "tip_in_hole": {"train_mean": _position_errors(target[train].mean(axis=0)[None], target[test])},
        "contact": {},
    }
    truth = contact[test]
    majority = bool(contact[train].mean() >= 0.5)
    result["contact"]["majority"] = {
        "accuracy": float(np.mean(truth == majority)),
        "f1": f1_score(np.full(len(truth), majority), truth),
    }
    if model.locator is not None:
        located = locate_all(model.locator, np.load(cache / "image.npy", mmap_mode="r")[test])
        result["tip_in_hole"]["located"] = _position_errors(proprio[test, :3] - located, target[test])
    # The hole's place itself, p_WH = p_WE − p_HE (H ∥ W): where the tip is does not tell it, but for the
    # steps a policy spends at the hole (p_HE ≈ 0, the bulk of a heuristic episode), so p_HE's median
    # flatters any input there.
    hole = proprio[:, :3] - target
    result["hole"] = {"train_mean": _position_errors(hole[train].mean(axis=0)[None], hole[test])}
    if model.locator is not None:
        result["hole"]["located"] = _position_errors(located, hole[test])
    if model.config.hole_head:  # the representation's own hole head (trained on experience labels), not fitted here
        with torch.no_grad():
            head = model.locate_hole(torch.from_numpy(z[test])).numpy()
        result["hole"]["hole head"] = _position_errors(head, hole[test, :2])
    order = np.random.default_rng(0).permutation(split["train"])
    result["positions"] = []
    for count in positions:
        if count > len(order):
            raise ValueError(f"probe positions {count}: the training split has {len(order)} episodes")
        fit = np.isin(episode_of, order[:count])
        row = {"positions": int(count), "samples": int(fit.sum())}
        for prefix, y in (("", target), ("hole ", hole)):
            row[f"{prefix}train_mean"] = _position_errors(y[fit].mean(axis=0)[None], y[test])["xy_median_mm"]
            for name in ("z", "proprio"):
                x = inputs[name]
                predicted, _ = ridge(x[fit], y[fit], x[val], y[val], x[test])
                row[f"{prefix}{name}"] = _position_errors(predicted, y[test])["xy_median_mm"]
                nonlinear = mlp(x[fit], y[fit], x[val], y[val], x[test])
                row[f"{prefix}{name} (MLP)"] = _position_errors(nonlinear, y[test])["xy_median_mm"]
        result["positions"].append(row)
    for name in ("z", "proprio"):
        predicted, strength = ridge(inputs[name][train], hole[train], inputs[name][val], hole[val], inputs[name][test])
        result["hole"][name] = {**_position_errors(predicted, hole[test]), "ridge": strength}
        nonlinear = mlp(inputs[name][train], hole[train], inputs[name][val], hole[val], inputs[name][test])
        result["hole"][f"{name} (MLP)"] = _position_errors(nonlinear, hole[test])
    for name, x in inputs.items():
        predicted, strength = ridge(x[train], target[train], x[val], target[val], x[test])
        result["tip_in_hole"][name] = {**_position_errors(predicted, target[test]), "ridge": strength}
        nonlinear = mlp(x[train], target[train], x[val], target[val], x[test])
        result["tip_in_hole"][f"{name} (MLP)"] = _position_errors(nonlinear, target[test])
        probability = logistic(x[train], contact[train], x[test])
        result["contact"][name] = {
            "accuracy": float(np.mean((probability > 0.5) == truth)),
            "f1": f1_score(probability > 0.5, truth),
        }
    return result
