"""Self-supervised training of the representation (spec.md section 4), CleanRL-style: one readable loop.

Loss = w_flow · flow endpoint error (mean over all pixels) + w_contact · contact BCE
+ w_alignment · alignment BCE [+ w_hole · hole MSE, with ``hole_locator``]. Flow and contact
are learned on the time-aligned samples only (a negative's F/T and proprio belong to another
moment); alignment and the hole on all. Adam, seeded; a checkpoint (model, optimiser, config, dataset version)
after every epoch, so a rerun resumes; curves to CSV and PNG.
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

from vt_drake.dataset.training import NEGATIVES
from vt_drake.learning.checkpoint import read_checkpoint, save_checkpoint
from vt_drake.learning.contact_baselines import contact_baselines, f1_score
from vt_drake.learning.model import ModelConfig, MultimodalModel
from vt_drake.reporting import pyplot, write_csv
from vt_drake.run_config import COUNT, NATURAL, POSITIVE, SEED, load_presets


@dataclasses.dataclass
class LossWeights:
    flow: float = 1.0
    contact: float = 1.0
    alignment: float = 1.0
    hole: float = 1.0  # with TrainConfig.hole_locator: the mean squared xy error in HOLE_SCALE units


@dataclasses.dataclass
class TrainConfig:
    collection: str = "logs/dataset"
    out: str = "logs/representation"
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig)
    weights: LossWeights = dataclasses.field(default_factory=LossWeights)
    epochs: int = 20
    batch_size: int = 64
    lr: float = 1e-4
    seed: int = 0
    device: str = "auto"  # "auto": CUDA when present, else CPU
    workers: int = 0
    max_batches: int = 0  # per epoch; 0 = the whole training split
    # Alignment negatives (vt_drake/dataset/training.py): "shifted" F/T within the episode (the
    # paper), or "cross_episode" F/T and proprio (the authors' code). Both are evaluated.
    negatives: str = "shifted"
    # CPU speed (benchmarks/bench_train.py); off by default, so the runs made before them stay reproducible
    # (they change float rounding, not the loss).
    channels_last: bool = False  # images and convolutions in channels-last memory layout
    decode_aligned_only: bool = False  # the flow decoded for the aligned samples alone (the loss reads no other)
    # The hole objective (a departure from the paper): a checkpoint holding an experience-trained
    # hole locator (vt-train-locator --collection), whose episode medians label the episodes that did not complete
    # (dataset.training.experience_hole_labels); the model then has its hole head. "": the paper's three objectives.
    hole_locator: str = ""
    # A representation checkpoint to start from (its weights, not its optimiser; a head it lacks starts fresh),
    # trained on the same collection (its normalisation must be the cache's). "": from scratch. A run that
    # resumes from its own last.pt ignores it.
    init: str = ""

    LIMITS: ClassVar[dict] = {
        **dict.fromkeys(("epochs", "batch_size"), COUNT),
        **dict.fromkeys(("workers", "max_batches"), NATURAL),
        "lr": POSITIVE,
        "seed": SEED,
        "negatives": NEGATIVES,
    }


TRAIN_PRESETS = load_presets(TrainConfig, "representation")  # quick, cpu, paper (vt_drake/presets.yaml)


HOLE_SCALE = 0.01  # m: the hole objective's unit of error (a 3 mm error costs 0.09)


def losses(out: dict, batch: dict, weights: LossWeights):
    """(total, parts) for one batch; see the module docstring."""
    aligned = batch["aligned"] > 0.5
    parts = {"alignment": F.binary_cross_entropy_with_logits(out["aligned"], batch["aligned"])}
    if "hole" in out:  # on every sample: the hole is in the image, whichever F/T window came with it
        parts["hole"] = F.mse_loss(out["hole"] / HOLE_SCALE, batch["hole"] / HOLE_SCALE)
    if aligned.any():
        flow = out["flow"] if len(out["flow"]) < len(aligned) else out["flow"][aligned]  # decoded for them alone
        if len(flow) != int(aligned.sum()):
            raise ValueError(f"losses: flow decoded for {len(out['flow'])} rows, neither all nor the aligned ones")
        epe = torch.linalg.vector_norm(flow - batch["flow"][aligned], dim=1)
        parts["flow"] = epe.mean()
        # Not where the contact horizon runs past the episode (a batch without the key: every label defined).
        scored = aligned & (batch["contact_defined"] > 0.5) if "contact_defined" in batch else aligned
        if scored.any():
            parts["contact"] = F.binary_cross_entropy_with_logits(out["contact"][scored], batch["contact"][scored])
        else:
            parts["contact"] = out["contact"].sum() * 0
    else:
        parts["flow"] = parts["contact"] = out["flow"].sum() * 0
    total = sum(getattr(weights, name) * value for name, value in parts.items())
    return total, {k: float(v.detach()) for k, v in parts.items()}


@torch.no_grad()
def evaluate(model, loader, device) -> dict:
    """Metrics against trivial baselines: zero flow; for contact the majority class and persistence
    (contact next if the newest F/T sample of the window is above the label's threshold, the
    strongest trivial predictor: contact tends to continue), and the model's F1 and accuracy on the
    onsets alone (samples not in contact now), where persistence cannot help; chance alignment.
    Contact is scored on the samples whose label is defined (the whole horizon inside the episode).
    (The proprioception-only baselines of the onsets: ``learning.contact_baselines``.)"""
    from vt_drake.dataset.labels import CONTACT_FORCE

    model.eval()
    sums = dict.fromkeys(["epe", "epe_moving", "zero_epe", "zero_epe_moving", "pixels", "moving"], 0.0)
    contact_pred, contact_true, persist_pred, aligned_pred, aligned_true, hole_error = [], [], [], [], [], []
    for batch in loader:
        batch = {k: v.to(device) for k, v in batch.items()}
        out = model(batch["image"], batch["ft"], batch["proprio"], batch["action"])
        keep = batch["aligned"] > 0.5
        if keep.any():
            error = torch.linalg.vector_norm(out["flow"][keep] - batch["flow"][keep], dim=1)
            zero = torch.linalg.vector_norm(batch["flow"][keep], dim=1)
            moving = batch["flow_mask"][keep]
            sums["epe"] += error.sum().item()
            sums["zero_epe"] += zero.sum().item()
            sums["epe_moving"] += error[moving].sum().item()
            sums["zero_epe_moving"] += zero[moving].sum().item()
            sums["pixels"] += error.numel()
            sums["moving"] += moving.sum().item()
            scored = keep & (batch["contact_defined"] > 0.5) if "contact_defined" in batch else keep
            contact_pred.append((out["contact"][scored] > 0).cpu().numpy())
            contact_true.append((batch["contact"][scored] > 0.5).cpu().numpy())
            newest = torch.linalg.vector_norm(batch["ft"][scored][:, -1, :3], dim=-1)  # N, SI units
            persist_pred.append((newest > CONTACT_FORCE).cpu().numpy())
        aligned_pred.append((out["aligned"] > 0).cpu().numpy())
        if "hole" in out and "hole" in batch:
            hole_error.append(torch.linalg.vector_norm(out["hole"] - batch["hole"], dim=1).cpu().numpy())
        aligned_true.append((batch["aligned"] > 0.5).cpu().numpy())
    model.train()
    cp, ct, pp = (np.concatenate(x) for x in (contact_pred, contact_true, persist_pred))
    ap, at = np.concatenate(aligned_pred), np.concatenate(aligned_true)
    # The hole head against its experience labels (its error against the plant's truth: vt-probe).
    hole = {"hole_label_error_mm": 1000 * float(np.median(np.concatenate(hole_error)))} if hole_error else {}
    return {
        **hole,
        "flow_epe": sums["epe"] / max(sums["pixels"], 1),
        "flow_epe_zero_baseline": sums["zero_epe"] / max(sums["pixels"], 1),
        "flow_epe_moving": sums["epe_moving"] / max(sums["moving"], 1),
        "flow_epe_moving_zero_baseline": sums["zero_epe_moving"] / max(sums["moving"], 1),
        "contact_accuracy": float(np.mean(cp == ct)),
        "contact_f1": f1_score(cp, ct),
        "contact_majority_baseline": float(max(ct.mean(), 1 - ct.mean())),
        "contact_persistence_accuracy": float(np.mean(pp == ct)),
        "contact_persistence_f1": f1_score(pp, ct),
        # Onsets: samples not in contact now (persistence predicts "no contact"; its onset F1 is 0).
        "contact_onset_f1": f1_score(cp[~pp], ct[~pp]),
        "contact_onset_accuracy": float(np.mean(cp[~pp] == ct[~pp])) if np.any(~pp) else float("nan"),
        "contact_onset_positives": int(np.sum(ct[~pp])),
        "alignment_accuracy": float(np.mean(ap == at)),
        "alignment_chance_baseline": float(max(at.mean(), 1 - at.mean())),
    }


def _device(name: str):
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def train(config: TrainConfig, progress: bool = True) -> dict:
    """Trains (or resumes) and returns the final validation and test metrics."""
    from vt_drake.dataset.training import build_cache, experience_hole_labels, make_loader, seed_epoch

    torch.manual_seed(config.seed)
    device = _device(config.device)
    out = Path(config.out)
    cache_info = json.loads((build_cache(config.collection) / "stamp.json").read_text())  # names a bad collection
    out.mkdir(parents=True, exist_ok=True)
    dataset_version = cache_info["stamp"]
    horizon = config.model.contact_horizon
    if config.model.hole_head and not config.hole_locator:
        raise ValueError(
            "model.hole_head: the hole head trains on labels that hole_locator gives; set it, or leave both"
        )
    hole_labels = experience_hole_labels(config.collection, config.hole_locator) if config.hole_locator else None
    loaders = {
        split: make_loader(
            config.collection,
            split,
            config.batch_size,
            config.workers,
            config.seed,
            negatives=config.negatives,
            contact_horizon=horizon,
            hole_labels=hole_labels,
        )
        for split in ("train", "val", "test")
    }
    model = MultimodalModel(dataclasses.replace(config.model, hole_head=hole_labels is not None)).to(device)
    layout = torch.channels_last if config.channels_last else torch.contiguous_format
    model = model.to(memory_format=layout)
    model.set_normalisation(cache_info["normalisation"])
    if hole_labels is not None:
        model.set_hole_labels(hole_labels[loaders["train"].dataset.indices])
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    start_epoch, history = 0, []
    last = out / "last.pt"
    if last.exists():
        state = read_checkpoint(last, device)
        if state["extra"].get("dataset") != dataset_version:
            raise ValueError(f"{last}: trained on another dataset version; use another --out")
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        start_epoch, history = state["epoch"], state["extra"]["history"]
    elif config.init:
        _start_from(model, config.init, device)
    for epoch in range(start_epoch, config.epochs):
        seed_epoch(loaders["train"], epoch, config.seed)
        began, seen, running = time.perf_counter(), 0, []
        batches = len(loaders["train"]) if not config.max_batches else min(config.max_batches, len(loaders["train"]))
        bar = tqdm(
            total=batches,
            desc=f"epoch {epoch + 1}/{config.epochs}",
            unit="sample",
            unit_scale=config.batch_size,
            disable=not progress,
        )
        for i, batch in enumerate(loaders["train"]):
            if i >= batches:
                break
            batch = {k: v.to(device) for k, v in batch.items()}
            image = batch["image"].contiguous(memory_format=layout)
            rows = batch["aligned"] > 0.5 if config.decode_aligned_only else None
            total, parts = losses(
                model(image, batch["ft"], batch["proprio"], batch["action"], rows), batch, config.weights
            )
            optimizer.zero_grad()
            total.backward()
            optimizer.step()
            seen += len(batch["image"])
            running.append({"loss": total.item(), **parts})
            mean = {k: np.mean([r[k] for r in running[-50:]]) for k in running[0]}
            bar.set_postfix(
                loss=f"{mean['loss']:.3f}",
                flow=f"{mean['flow']:.3f}",
                contact=f"{mean['contact']:.3f}",
                align=f"{mean['alignment']:.3f}",
                refresh=False,
            )
            bar.update()
        bar.close()
        metrics = evaluate(model, loaders["val"], device)
        train_means = {f"train_{k}": float(np.mean([r[k] for r in running])) for k in running[0]}
        history.append(
            {
                "epoch": epoch + 1,
                **train_means,
                **{f"val_{k}": v for k, v in metrics.items()},
                "samples_per_s": seen / (time.perf_counter() - began),
            }
        )
        save_checkpoint(
            last,
            model,
            optimizer,
            epoch + 1,
            {
                "dataset": dataset_version,
                "history": history,
                "config": json.dumps(dataclasses.asdict(config)),
            },
        )
    result = {"val": evaluate(model, loaders["val"], device), "test": evaluate(model, loaders["test"], device)}
    for kind in NEGATIVES:  # alignment against either kind of negative, on the same samples
        for split in ("val", "test"):
            loader = make_loader(
                config.collection,
                split,
                config.batch_size,
                config.workers,
                config.seed,
                negatives=kind,
                contact_horizon=horizon,
            )
            result[split][f"alignment_accuracy_{kind}"] = evaluate(model, loader, device)["alignment_accuracy"]
    if horizon > 1:  # the model's onsets beside the proprioception-only baselines, on the same samples (all aligned)
        for split, scores in contact_baselines(config.collection, horizon, seed=config.seed).items():
            loader = make_loader(
                config.collection, split, config.batch_size, config.workers, negative_share=0.0, contact_horizon=horizon
            )
            metrics = evaluate(model, loader, device)
            model_scores = {k: metrics[f"contact_{k}"] for k in ("onset_f1", "onset_accuracy", "onset_positives")}
            result[split]["contact_onsets"] = {"model": model_scores, **scores}
    _write_curves(out, history)
    flow_figure(model, _most_moving(loaders["test"].dataset), FIGURE_ACTIONS, out / "flow_predictions.png", device)
    (out / "metrics.json").write_text(json.dumps({**result, "history": history}, indent=1))
    return result


def _start_from(model, path, device) -> None:
    """Loads the weights of the representation checkpoint ``path`` into ``model`` (``TrainConfig.init``): its
    normalisation must equal the model's (the same collection's cache); heads it lacks keep their fresh
    weights, its hole locator is not taken."""
    weights = {k: v for k, v in read_checkpoint(path, device)["model"].items() if not k.startswith("locator.")}
    for name in ("ft_mean", "ft_std", "proprio_mean", "proprio_std"):
        if name in weights and not torch.allclose(weights[name], getattr(model, name), rtol=1e-4, atol=1e-6):
            raise ValueError(f"init {path}: its {name} is not this collection's; it was trained on another one")
    missing, unexpected = model.load_state_dict(weights, strict=False)
    missing = [k for k in missing if not k.startswith("hole_")]  # a head it lacks keeps its fresh weights
    if missing or unexpected:
        raise ValueError(f"init {path}: not this model's layout (missing {missing}, unexpected {unexpected})")


FIGURE_ACTIONS = [[0.01, 0, 0], [-0.01, 0, 0], [0, 0.01, 0], [0, 0, -0.01]]  # m


def _most_moving(dataset, stride: int = 5) -> dict:
    """The sample (of every ``stride``-th) with the most labelled motion, for the figure."""
    candidates = range(0, len(dataset), stride)
    return dataset[max(candidates, key=lambda n: float(dataset[n]["flow"].abs().sum()))]


def _write_curves(out: Path, history: list[dict]) -> None:
    if not history:
        return
    write_csv(out / "curves.csv", history)
    plt = pyplot()

    epochs = [h["epoch"] for h in history]
    figure, axes = plt.subplots(1, 3, figsize=(13, 3.5))
    axes[0].plot(epochs, [h["train_loss"] for h in history], label="train loss")
    axes[1].plot(epochs, [h["val_flow_epe_moving"] for h in history], label="val EPE, moving px")
    axes[1].plot(epochs, [h["val_flow_epe_moving_zero_baseline"] for h in history], "--", label="zero flow")
    axes[2].plot(epochs, [h["val_contact_accuracy"] for h in history], label="contact acc")
    axes[2].plot(epochs, [h["val_alignment_accuracy"] for h in history], label="alignment acc")
    axes[2].plot(epochs, [h["val_contact_majority_baseline"] for h in history], "--", label="contact majority")
    for a in axes:
        a.set_xlabel("epoch")
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(out / "curves.png", dpi=90)
    plt.close(figure)


@torch.no_grad()
def flow_figure(model, sample: dict, actions, path, device="cpu") -> None:
    """Predicted flow for the same image under different next actions (colour wheel), to PNG.

    ``sample``: one dataset sample (tensors, as ``MultimodalDataset`` returns them);
    ``actions``: (K, 3) next actions, metres in W.
    """
    plt = pyplot()

    from vt_drake.dataset.visualize import flow_to_color

    model.eval()
    actions = torch.as_tensor(np.asarray(actions), dtype=torch.float32, device=device)
    k = len(actions)
    horizon = model.config.contact_horizon
    conditioning = actions if horizon == 1 else actions[:, None].expand(k, horizon, 3)  # the action held H steps
    image, ft, proprio = (
        sample[name].to(device).unsqueeze(0).expand(k, *sample[name].shape) for name in ("image", "ft", "proprio")
    )
    flow = model(image, ft, proprio, conditioning)["flow"]
    flow = flow.permute(0, 2, 3, 1).cpu().numpy()
    scale = max(float(np.linalg.norm(flow, axis=-1).max()), 1e-6)
    figure, axes = plt.subplots(1, k + 1, figsize=(3 * (k + 1), 3.2))
    axes[0].imshow(sample["image"].permute(1, 2, 0).cpu().numpy())
    axes[0].set_title("image")
    for i in range(k):
        axes[i + 1].imshow(flow_to_color(flow[i], scale))
        axes[i + 1].set_title(f"Δx = {np.round(1000 * actions[i].cpu().numpy(), 1).tolist()} mm", fontsize=8)
    for a in axes:
        a.axis("off")
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
    model.train()
