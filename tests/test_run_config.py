"""Run configs: the typed loader and a run folder's settings guard."""

import dataclasses
import json

import pytest

from vt_drake.run_config import guard_run, load_config


@dataclasses.dataclass
class Inner:
    rate: float = 0.5


@dataclasses.dataclass
class Run:
    out: str = "logs/run"
    episodes: int = 10
    inner: Inner = dataclasses.field(default_factory=Inner)
    names: dict[str, str] = dataclasses.field(default_factory=lambda: {"square": "a.pt"})


def test_load_config_keeps_defaults_names_unknown_keys_and_takes_a_dict_as_given():
    config = load_config(Run, {"episodes": 3, "inner": {}, "names": {}})
    assert config == Run(episodes=3, names={})  # a dict given replaces the default one, it is not merged
    with pytest.raises(RuntimeError, match="epsiodes"):
        load_config(Run, {"epsiodes": 3})


def test_guard_run_names_a_changed_setting_resumes_an_older_folder_and_leaves_a_matching_file(tmp_path):
    guard_run(tmp_path, Run(), "test")
    saved = tmp_path / "config.json"
    assert json.loads(saved.read_text())["episodes"] == 10
    written = saved.stat().st_mtime_ns
    guard_run(tmp_path, Run(out="elsewhere"), "test", {"out"})  # where it runs may change
    assert saved.stat().st_mtime_ns == written
    with pytest.raises(ValueError, match=r"holds a test run with other settings \(episodes, inner\)"):
        guard_run(tmp_path, Run(episodes=11, inner=Inner(0.1)), "test")
    saved.write_text(json.dumps({"out": "logs/run", "episodes": 10}))  # written before inner and names existed
    guard_run(tmp_path, Run(), "test")
    with pytest.raises(ValueError, match=r"\(names\)"):
        guard_run(tmp_path, Run(names={}), "test")


def test_a_command_takes_any_setting_from_a_config_file_and_set(tmp_path):
    """--config (a run folder's config.json: its digest key dropped) over the preset, --set's dotted keys
    over both, nested configs merged key by key; an unknown key or a malformed --set is a usage error."""
    import argparse

    from sims.cli import add_config_arguments, resolve_config
    from vt_drake.experiments.ablation import ABLATION_PRESETS, AblationConfig
    from vt_drake.rl.trpo import TRPO_PRESETS, TrpoConfig

    parser = argparse.ArgumentParser()
    add_config_arguments(parser)
    saved = tmp_path / "config.json"
    saved.write_text(json.dumps({"seed": 3, "reward": {"stop_reward": -10.0}, "representation_sha256": "ab"}))
    args = parser.parse_args(["--config", str(saved), "--set", "episodes=0", "--set", "reward.force_penalty=0.05"])
    config = resolve_config(TrpoConfig, TRPO_PRESETS["zoo"], args)
    assert config == dataclasses.replace(
        TRPO_PRESETS["zoo"], seed=3, episodes=0, reward={"stop_reward": -10.0, "force_penalty": 0.05}
    )
    args = parser.parse_args(["--set", "policy.demonstrations=50", "--set", "clearances=[0.001]"])
    config = resolve_config(AblationConfig, ABLATION_PRESETS["cpu"], args)
    assert (config.policy.demonstrations, config.policy.n_steps, config.clearances) == (50, 1024, [0.001])
    with pytest.raises(ValueError, match="epsiodes"):
        resolve_config(TrpoConfig, TRPO_PRESETS["zoo"], parser.parse_args(["--set", "epsiodes=3"]))
    with pytest.raises(ValueError, match="KEY=VALUE"):
        resolve_config(TrpoConfig, TRPO_PRESETS["zoo"], parser.parse_args(["--set", "episodes"]))


def test_every_committed_run_folder_reads_back_into_its_config():
    """A committed run resumes only if its config.json reads back (the guard's first step): every TRPO,
    ablation and transfer folder under results/ does, with no setting lost."""
    from pathlib import Path

    from vt_drake.experiments.ablation import AblationConfig
    from vt_drake.experiments.transfer import TransferConfig
    from vt_drake.rl.trpo import TrpoConfig
    from vt_drake.run_config import DERIVED, plain

    def schema(raw):
        if "n_steps" in raw:
            return TrpoConfig
        return AblationConfig if "modalities" in raw else TransferConfig if "targets" in raw else None

    checked = 0
    for path in sorted(Path(__file__).parents[1].glob("results/**/config.json")):
        raw = json.loads(path.read_text())
        if schema(raw) is None:
            continue
        settings = {k: v for k, v in raw.items() if k not in DERIVED}
        assert _holds(plain(load_config(schema(raw), settings)), settings), path
        checked += 1
    assert checked >= 20


def _holds(config: dict, saved: dict) -> bool:
    """Every saved setting, nested ones included, is in ``config`` with its value."""
    return all(
        _holds(config[k], v) if isinstance(v, dict) and isinstance(config.get(k), dict) else config.get(k) == v
        for k, v in saved.items()
    )
