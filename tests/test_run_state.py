"""A run folder's state runs no code when read (rl.run_state): payloads planted in every file of it."""

import base64
import json
import pickle
import shutil
import zipfile

import numpy as np
import pytest
import torch

from vt_drake.rl.run_state import load_normalizer, save_normalizer
from vt_drake.rl.trpo import TrpoConfig, train_policy


class Payload:
    """Unpickled, it writes a marker file (what an attacker's os.system would do)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A finished tiny run (the privileged state, normalised) and its config."""
    folder = tmp_path_factory.mktemp("run")
    config = TrpoConfig(observation="state", representation=None, out=str(folder), normalize=True, episodes=2,
                        max_steps=8, eval_every=2, eval_trials=1, n_steps=16)  # fmt: skip
    train_policy(config, progress=False)
    return folder, config


def _copy(run, tmp_path):
    folder, config = run
    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    (copy / "policy.pt").unlink()  # a finished run remakes it: every saved file is read
    return copy, TrpoConfig(**{**config.__dict__, "out": str(copy)})


def _rewrite_zip(path, name, content: bytes):
    with zipfile.ZipFile(path) as archive:
        entries = {n: archive.read(n) for n in archive.namelist()}
    entries[name] = content
    with zipfile.ZipFile(path, "w") as archive:
        for n, c in entries.items():
            archive.writestr(n, c)


def test_a_run_folder_holds_no_pickle(run):
    folder, _ = run
    assert not (folder / "vecnormalize.pkl").exists() and (folder / "vecnormalize.npz").exists()
    with zipfile.ZipFile(folder / "trpo.zip") as archive:
        data = json.loads(archive.read("data"))
    assert not [k for k, v in data.items() if isinstance(v, dict) and ":serialized:" in v]


def _plant_serialized_data(copy, marker):
    with zipfile.ZipFile(copy / "trpo.zip") as archive:
        data = json.loads(archive.read("data"))
    blob = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    data["lr_schedule"] = {":type:": "<class 'function'>", ":serialized:": blob}
    _rewrite_zip(copy / "trpo.zip", "data", json.dumps(data).encode())


def _plant_policy_weights(copy, marker):
    _rewrite_zip(copy / "trpo.zip", "policy.pth", pickle.dumps(Payload(marker)))


def _plant_old_normalizer(copy, marker):
    (copy / "vecnormalize.pkl").write_bytes(pickle.dumps(Payload(marker)))


def _plant_normalizer_array(copy, marker):
    np.savez(copy / "vecnormalize.npz", obs_mean=np.array([Payload(marker)], dtype=object))


@pytest.mark.parametrize(
    "plant, error",
    [
        (_plant_serialized_data, "vt-convert-run"),
        (_plant_policy_weights, "trpo.zip: not a run's saved weights"),
        (_plant_old_normalizer, "vt-convert-run"),
        (_plant_normalizer_array, "not a normaliser's statistics"),
    ],
)
def test_a_payload_in_any_file_of_a_run_folder_never_runs(run, tmp_path, plant, error):
    copy, config = _copy(run, tmp_path)
    marker = tmp_path / "pwned"
    plant(copy, marker)
    with pytest.raises(Exception, match=error):
        train_policy(config, progress=False)
    assert not marker.exists()


def test_the_normalizer_round_trips_as_arrays(run, tmp_path):
    folder, _ = run
    loaded = load_normalizer(folder, None)
    save_normalizer(loaded, tmp_path)
    again = load_normalizer(tmp_path, None)
    for key in ("clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs", "norm_reward"):
        assert getattr(again, key) == getattr(loaded, key)
    np.testing.assert_array_equal(again.obs_rms.mean, loaded.obs_rms.mean)
    np.testing.assert_array_equal(again.obs_rms.var, loaded.obs_rms.var)
    assert again.obs_rms.count == loaded.obs_rms.count > 10


def test_an_old_run_folder_is_converted_only_when_asked(run, tmp_path):
    """A folder in the old format (sb3's pickled normaliser and zip data) is refused, naming the converter;
    vt-convert-run turns it into one that exports the same policy."""
    from sb3_contrib import TRPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from sims.convert_run import main as convert
    from vt_drake.rl.env import PegInsertionEnv
    from vt_drake.rl.run_state import load_model

    copy, config = _copy(run, tmp_path)
    env = VecNormalize(DummyVecEnv([lambda: PegInsertionEnv(observation="state", max_steps=8)]))
    model = TRPO("MlpPolicy", env, n_steps=16, policy_kwargs={"net_arch": [64, 64], "log_std_init": -0.5})
    load_model(model, run[0])
    model.save(copy / "trpo.zip")  # sb3's own format: cloudpickled objects in data
    source = load_normalizer(run[0], None)
    env.obs_rms, env.ret_rms = source.obs_rms, source.ret_rms
    env.save(str(copy / "vecnormalize.pkl"))
    (copy / "vecnormalize.npz").unlink()
    with pytest.raises(ValueError, match=f"vt-convert-run {copy}"):
        train_policy(config, progress=False)
    convert([str(copy)])
    train_policy(config, progress=False)
    remade = torch.load(copy / "policy.pt", weights_only=True)["policy"]["state"]
    original = torch.load(run[0] / "policy.pt", weights_only=True)["policy"]["state"]
    assert all(torch.equal(remade[k], original[k]) for k in original)
    assert not (copy / "vecnormalize.pkl").exists() and (copy / "vecnormalize.npz").exists()


def test_a_pickle_planted_as_any_file_of_a_run_folder_never_runs(run, tmp_path):
    """Every file of a finished run, replaced by a pickle that would write a marker (and the scenario by a
    YAML code tag): resuming or exporting the run, loading its policy and its scenario run none of them."""
    from vt_drake.policies.torch_policy import load_policy
    from vt_drake.scenario import load_scenario

    folder, config = run
    names = sorted(p.name for p in folder.iterdir() if p.is_file())
    assert {"trpo.zip", "vecnormalize.npz", "policy.pt", "config.json", "progress.json", "scenario.yaml"} <= set(names)
    for name in names:
        copy = tmp_path / name
        shutil.copytree(folder, copy)
        marker = tmp_path / f"pwned-{name}"
        payload = pickle.dumps(Payload(marker))
        if name.endswith(".yaml"):
            payload = f"x: !!python/object/apply:builtins.open [{str(marker)!r}, w]\n".encode()
        (copy / name).write_bytes(payload)
        readers = [
            lambda copy=copy: train_policy(TrpoConfig(**{**config.__dict__, "out": str(copy)}), progress=False),
            lambda copy=copy: load_policy(copy / "policy.pt"),
            lambda copy=copy: load_scenario(copy / "scenario.yaml"),
        ]
        for read in readers:
            try:
                read()
            except Exception:  # refused: what matters is that nothing ran
                pass
        assert not marker.exists(), name
