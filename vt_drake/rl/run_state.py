"""A TRPO run's state on disk, in formats that run no code when read.

sb3 saves a model as a zip whose ``data`` entry holds cloudpickled objects (spaces, schedules, classes)
and a ``VecNormalize`` as a pickle: loading either (``TRPO.load``, ``VecNormalize.load``) runs whatever a
file planted there says. A run folder here holds instead

- ``trpo.zip``: sb3's zip with every cloudpickled entry of ``data`` removed (``save_model``); the weights
  (``policy.pth``, ``policy.optimizer.pth``) are read with ``torch.load(weights_only=True)``
  (``model.set_parameters``) and the plain counters of ``data`` as JSON (``load_model``), into a model
  built afresh from the run's config;
- ``vecnormalize.npz``: the normaliser's statistics and settings as arrays (``save_normalizer``), read
  with ``np.load(allow_pickle=False)``.

A folder written before (``vecnormalize.pkl``, or pickles in the zip) is refused with the command that
converts it (``vt-convert-run``, ``convert_run``: the one place that reads the old pickles, on the user's
word that the folder is theirs).
"""

import contextlib
import json
import types
import zipfile
from pathlib import Path

import numpy as np

# The counters of a model's data that a resumed run continues from (plain JSON values).
COUNTERS = ("num_timesteps", "_n_updates", "_episode_num", "_current_progress_remaining", "_total_timesteps")
NORMALIZER_FLOATS = ("clip_obs", "clip_reward", "gamma", "epsilon")
NORMALIZER_FLAGS = ("norm_obs", "norm_reward", "training")


def _old_format(folder: Path) -> str | None:
    """Why ``folder`` is a run folder of the old format (None: it is not)."""
    if (folder / "vecnormalize.pkl").exists():
        return "it holds vecnormalize.pkl (a pickle)"
    zip_path = folder / "trpo.zip"
    if zip_path.exists():
        with zipfile.ZipFile(zip_path) as archive:
            data = json.loads(archive.read("data"))
        if any(isinstance(v, dict) and ":serialized:" in v for v in data.values()):
            return "its trpo.zip holds pickled objects"
    return None


def check_format(folder) -> None:
    """Refuses a run folder written before this format, naming the command that converts it."""
    folder = Path(folder)
    why = _old_format(folder)
    if why:
        raise ValueError(
            f"run folder {folder}: written before run state stopped carrying code ({why}); convert it, if it is "
            f"yours, with: vt-convert-run {folder}"
        )


def _strip(zip_path: Path) -> None:
    """Rewrites sb3's zip with the cloudpickled entries of ``data`` left out."""
    with zipfile.ZipFile(zip_path) as archive:
        entries = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(entries["data"])
    entries["data"] = json.dumps(
        {k: v for k, v in data.items() if not (isinstance(v, dict) and ":serialized:" in v)}, indent=4
    ).encode()
    partial = zip_path.with_name(zip_path.name + ".partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, content in entries.items():
            archive.writestr(name, content)
    partial.replace(zip_path)


def save_model(model, folder) -> None:
    """``model`` (sb3) as ``trpo.zip`` without its pickled objects."""
    path = Path(folder) / "trpo.zip"
    model.save(path)
    _strip(path)


def load_model(model, folder) -> None:
    """Into ``model`` (built afresh from the run's config, as a new run builds it): the weights and the
    optimiser's state of ``folder/trpo.zip`` (read without running code) and its counters."""
    path = Path(folder) / "trpo.zip"
    check_format(Path(folder))
    with _named(path):
        model.set_parameters(str(path), exact_match=True, device=model.device)
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    for key in COUNTERS:
        if key in data:
            setattr(model, key, data[key])


def policy_parameters(folder) -> dict:
    """The policy's state dict in ``folder/trpo.zip`` (tensors, read without running code)."""
    from stable_baselines3.common.save_util import load_from_zip_file

    check_format(Path(folder))
    path = Path(folder) / "trpo.zip"
    with _named(path):
        _, parameters, _ = load_from_zip_file(str(path), device="cpu", load_data=False)
        return parameters["policy"]


@contextlib.contextmanager
def _named(path: Path):
    """A file that does not load as weights (torch refusing a pickled object, a foreign or cut zip) is an
    error naming it, in one line."""
    try:
        yield
    except (ValueError, FileNotFoundError):
        raise
    except Exception as error:
        first = (str(error).strip().splitlines() or [""])[0]
        raise ValueError(f"{path}: not a run's saved weights ({type(error).__name__}: {first})") from None


def save_normalizer(normalizer, folder) -> None:
    """A ``VecNormalize``'s statistics and settings as ``vecnormalize.npz`` (arrays only)."""
    arrays = {
        "obs_mean": normalizer.obs_rms.mean,
        "obs_var": normalizer.obs_rms.var,
        "obs_count": np.float64(normalizer.obs_rms.count),
        "ret_mean": np.asarray(normalizer.ret_rms.mean, np.float64),
        "ret_var": np.asarray(normalizer.ret_rms.var, np.float64),
        "ret_count": np.float64(normalizer.ret_rms.count),
        **{key: np.float64(getattr(normalizer, key)) for key in NORMALIZER_FLOATS},
        **{key: np.bool_(getattr(normalizer, key)) for key in NORMALIZER_FLAGS},
    }
    path = Path(folder) / "vecnormalize.npz"
    partial = path.with_name("vecnormalize.partial.npz")
    np.savez(partial, **arrays)
    partial.replace(path)


def load_normalizer(folder, venv):
    """A ``VecNormalize`` around ``venv`` (None: the statistics alone, for exporting a policy) with the
    statistics of ``folder/vecnormalize.npz``."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd
    from stable_baselines3.common.vec_env import VecNormalize

    check_format(Path(folder))
    path = Path(folder) / "vecnormalize.npz"
    try:
        with np.load(path, allow_pickle=False) as saved:
            arrays = {key: saved[key] for key in saved.files}
    except (OSError, ValueError) as error:
        raise ValueError(f"{path}: not a normaliser's statistics ({error})") from None
    flags = {key: bool(arrays[key]) for key in NORMALIZER_FLAGS}
    floats = {key: float(arrays[key]) for key in NORMALIZER_FLOATS}
    if venv is None:  # no environment: the statistics an exported policy needs
        normalizer = types.SimpleNamespace(**flags, **floats)
    else:  # as VecNormalize.load: the running returns start at zero
        normalizer = VecNormalize(venv, norm_obs=flags["norm_obs"], norm_reward=flags["norm_reward"], **floats)
        normalizer.training = flags["training"]
    normalizer.obs_rms = RunningMeanStd(shape=arrays["obs_mean"].shape)
    normalizer.obs_rms.mean, normalizer.obs_rms.var = arrays["obs_mean"], arrays["obs_var"]
    normalizer.obs_rms.count = float(arrays["obs_count"])
    normalizer.ret_rms = RunningMeanStd(shape=())
    normalizer.ret_rms.mean, normalizer.ret_rms.var = arrays["ret_mean"], arrays["ret_var"]
    normalizer.ret_rms.count = float(arrays["ret_count"])
    return normalizer


def freeze_observation_statistics(normalizer) -> None:
    """Keeps a ``VecNormalize``'s observation mean and variance as they are from now on (its returns'
    statistics still run): its ``obs_rms`` becomes one whose ``update`` changes nothing, and values set on
    it later (the demonstrations' statistics, ``rl.demonstrations.clone``) hold."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    class Frozen(RunningMeanStd):
        def update(self, arr) -> None:
            pass

    frozen = Frozen(shape=normalizer.obs_rms.mean.shape)
    frozen.mean, frozen.var, frozen.count = normalizer.obs_rms.mean, normalizer.obs_rms.var, normalizer.obs_rms.count
    normalizer.obs_rms = frozen


def convert_run(folder) -> list[str]:
    """Converts a run folder of the old format in place: reads its pickles (``TRPO.load``'s data and
    ``vecnormalize.pkl``; only for a folder its user trusts), writes ``vecnormalize.npz`` and the stripped
    ``trpo.zip``, and removes ``vecnormalize.pkl``. Returns what it did (nothing for a converted folder)."""
    import pickle

    folder, done = Path(folder), []
    if not (folder / "trpo.zip").exists():
        raise FileNotFoundError(f"run folder {folder}: no trpo.zip")
    old = folder / "vecnormalize.pkl"
    if old.exists():
        with open(old, "rb") as f:
            normalizer = pickle.load(f)  # noqa: S301 (the conversion the user asked for, of their folder)
        save_normalizer(normalizer, folder)
        old.unlink()
        done.append("vecnormalize.pkl -> vecnormalize.npz")
    if _old_format(folder):
        _strip(folder / "trpo.zip")
        done.append("trpo.zip: pickled entries removed")
    return done
