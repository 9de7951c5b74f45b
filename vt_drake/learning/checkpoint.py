"""The checkpoint format of representations, hole locators and policies, and its one reader.

A checkpoint is a ``torch.save`` of a dict of tensors and plain values (no pickled objects), read with
``torch.load(weights_only=True)`` (``read_checkpoint``), so loading one never executes code:

| key            | what                                                                        |
|----------------|-----------------------------------------------------------------------------|
| format         | FORMAT_VERSION (absent in files written before it existed: version 0, the same layout) |
| model          | the representation's state dict (``MultimodalModel``)                       |
| model_config   | ``ModelConfig`` as a dict                                                   |
| locator_config | ``LocatorConfig`` as a dict, or None (the locator's weights are in ``model``) |
| optimizer      | the optimiser's state dict (training checkpoints), or None                 |
| epoch, extra   | training progress; ``extra``: the dataset version, history, normalisation  |
| policy         | (policy.pt only) the actor's state dict, max_action, action_map, sizes, observation kind |

``save_checkpoint`` writes what ``train`` and ``train_locator`` make; ``load_checkpoint`` rebuilds the model
(with its locator when the file has one; ``locator_memory`` sets the locator's memory at load time, the
file unchanged); ``torch_policy.save_policy`` / ``load_policy`` add and read the
``policy`` entry. Deployed code (policies, the env) reads checkpoints through here, not the training loops.
"""

import contextlib
import dataclasses

import torch

from vt_drake.learning.locator import HoleLocator, LocatorConfig
from vt_drake.learning.model import ModelConfig, MultimodalModel

FORMAT_VERSION = 1


@contextlib.contextmanager
def malformed(path):
    """A checkpoint that loads but lacks a key, or whose tensors do not fit the model it names, is a
    ValueError naming the file and the problem in one line."""
    try:
        yield
    except (KeyError, TypeError, RuntimeError, AttributeError) as error:
        first = (str(error).strip().splitlines() or [""])[0]
        raise ValueError(f"checkpoint {path}: malformed ({type(error).__name__}: {first})") from None


def read_checkpoint(path, device="cpu") -> dict:
    """A checkpoint's dict, loaded without executing pickled code; a file that is not one is a named error."""
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except FileNotFoundError:
        raise FileNotFoundError(f"checkpoint {path}: no such file") from None
    except Exception as error:  # an unpickling error, a truncated or foreign file: its first line (torch's run on)
        first = (str(error).strip().splitlines() or [""])[0]
        raise ValueError(f"checkpoint {path}: not a vt_drake checkpoint ({type(error).__name__}: {first})") from None
    if not isinstance(state, dict) or not ({"model", "policy"} & set(state)):
        raise ValueError(f"checkpoint {path}: not a vt_drake checkpoint (no 'model' or 'policy' entry)")
    if state.get("format", 0) > FORMAT_VERSION:
        raise ValueError(f"checkpoint {path}: format {state['format']} is newer than this reader's {FORMAT_VERSION}")
    return state


def save_checkpoint(path, model, optimizer, epoch: int, extra: dict | None = None) -> None:
    torch.save(
        {
            "format": FORMAT_VERSION,
            "model": model.state_dict(),
            "model_config": dataclasses.asdict(model.config),
            "locator_config": None if model.locator is None else dataclasses.asdict(model.locator.config),
            "optimizer": optimizer.state_dict() if optimizer is not None else None,
            "epoch": epoch,
            "extra": extra or {},
        },
        path,
    )


def load_checkpoint(path, device="cpu", locator_memory: int | None = None):
    """(model, the checkpoint's dict); the model is rebuilt from the saved config, with its hole locator
    (``learning.locator``) when the checkpoint has one. ``locator_memory`` (policy steps, ≥ 1) replaces the
    locator's ``memory`` (``policies.observation``: the hole is the median of the episode's last K
    estimates); None keeps the file's."""
    state = read_checkpoint(path, device)
    with malformed(path):
        return _rebuild(path, state, device, locator_memory), state


def _rebuild(path, state: dict, device, locator_memory):
    model = MultimodalModel(ModelConfig(**state["model_config"]))
    locator_config = state.get("locator_config")
    if locator_memory is not None:
        if locator_config is None:
            raise ValueError(f"checkpoint {path}: locator memory {locator_memory} given, but it has no hole locator")
        if locator_memory < 1:
            raise ValueError(f"locator memory {locator_memory}: expected at least 1 policy step")
        locator_config = {**locator_config, "memory": int(locator_memory)}
    if locator_config is not None:
        model.locator = HoleLocator(LocatorConfig(**locator_config))
    model.load_state_dict(state["model"])
    return model.to(device)
