"""The representation checkpoint: the model's weights and config, its hole locator's, and training state.

``save_checkpoint`` writes what ``train`` and ``train_locator`` make; ``load_checkpoint`` rebuilds the model
(with its locator when the file has one). Deployed code (policies, the env) reads checkpoints through here,
not through the training loops.
"""

import dataclasses

import torch

from vt_drake.learning.locator import HoleLocator, LocatorConfig
from vt_drake.learning.model import ModelConfig, MultimodalModel


def save_checkpoint(path, model, optimizer, epoch: int, extra: dict | None = None) -> None:
    torch.save(
        {
            "model": model.state_dict(),
            "model_config": dataclasses.asdict(model.config),
            "locator_config": None if model.locator is None else dataclasses.asdict(model.locator.config),
            "optimizer": optimizer.state_dict() if optimizer is not None else None,
            "epoch": epoch,
            "extra": extra or {},
        },
        path,
    )


def load_checkpoint(path, device="cpu"):
    """(model, the checkpoint's dict); the model is rebuilt from the saved config, with its hole locator
    (``learning.locator``) when the checkpoint has one."""
    state = torch.load(path, map_location=device, weights_only=False)
    model = MultimodalModel(ModelConfig(**state["model_config"]))
    if state.get("locator_config") is not None:
        model.locator = HoleLocator(LocatorConfig(**state["locator_config"]))
    model.load_state_dict(state["model"])
    model.to(device)
    return model, state
