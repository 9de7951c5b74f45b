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


def test_a_command_takes_any_setting_from_a_flag_a_config_file_and_set(tmp_path):
    """Each setting's flag, generated from the dataclass, over --config's file (a run folder's config.json:
    its digest key dropped) over the preset; --set's dotted keys over all; nested configs merged key by
    key; an unknown key, a malformed --set or a value outside the class's LIMITS is a usage error."""
    import argparse

    from sims.cli import add_config_arguments, resolve_config
    from vt_drake.experiments.ablation import ABLATION_PRESETS, AblationConfig
    from vt_drake.rl.trpo import TRPO_PRESETS, TrpoConfig

    parser = argparse.ArgumentParser()
    add_config_arguments(parser, TrpoConfig)
    saved = tmp_path / "config.json"
    saved.write_text(json.dumps({"seed": 3, "reward": {"stop_reward": -10.0}, "representation_sha256": "ab"}))
    args = parser.parse_args(
        ["--config", str(saved), "--set", "episodes=0", "--set", "reward.force_penalty=0.05", "--seed", "4"]
    )
    config = resolve_config(TrpoConfig, TRPO_PRESETS["zoo"], args)
    assert config == dataclasses.replace(
        TRPO_PRESETS["zoo"], seed=4, episodes=0, reward={"stop_reward": -10.0, "force_penalty": 0.05}
    )
    args = parser.parse_args(["--reward", "speed_penalty=50", "--dagger-stochastic", "--init-from", "none"])
    config = resolve_config(TrpoConfig, dataclasses.replace(TRPO_PRESETS["zoo"], init_from="run"), args)
    assert (config.reward, config.dagger_stochastic, config.init_from) == ({"speed_penalty": 50.0}, True, None)
    args = parser.parse_args(["--set", "seed=5", "--seed", "4"])
    assert resolve_config(TrpoConfig, TRPO_PRESETS["zoo"], args).seed == 5  # --set last
    with pytest.raises(ValueError, match="epsiodes"):
        resolve_config(TrpoConfig, TRPO_PRESETS["zoo"], parser.parse_args(["--set", "epsiodes=3"]))
    with pytest.raises(ValueError, match="KEY=VALUE"):
        resolve_config(TrpoConfig, TRPO_PRESETS["zoo"], parser.parse_args(["--set", "episodes"]))
    with pytest.raises(ValueError, match="setting episodes: -3 is not a whole number >= 0"):
        resolve_config(TrpoConfig, TRPO_PRESETS["zoo"], parser.parse_args(["--set", "episodes=-3"]))
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, AblationConfig)
    args = parser.parse_args(["--policy.demonstrations", "50", "--clearances", "0.001", "--representations", "a=b"])
    config = resolve_config(AblationConfig, ABLATION_PRESETS["cpu"], args)
    assert (config.policy.demonstrations, config.policy.n_steps, config.clearances) == (50, 1024, [0.001])
    assert config.representations == {"a": "b"}


SCHEMAS = [
    "vt_drake.rl.trpo.TrpoConfig",
    "vt_drake.learning.train.TrainConfig",
    "vt_drake.learning.locator_training.LocatorTrainConfig",
    "vt_drake.experiments.ablation.AblationConfig",
    "vt_drake.experiments.transfer.TransferConfig",
]


@pytest.mark.parametrize("name", SCHEMAS)
def test_every_setting_has_a_flag_that_gives_its_value(name):
    """Every setting of a run config (nested ones dotted) has a flag, and the flag carries a value of the
    setting's type: a config's own values, given as text, resolve to it again."""
    import argparse
    import importlib

    from sims.cli import add_config_arguments, resolve_config
    from vt_drake.experiments.transfer import TRANSFER_PRESETS

    module, _, cls = name.rpartition(".")
    schema = getattr(importlib.import_module(module), cls)
    base = TRANSFER_PRESETS["cpu"] if cls == "TransferConfig" else schema()  # its locators: a dict not empty
    parser = argparse.ArgumentParser()
    add_config_arguments(parser, schema)
    argv, flags = [], 0

    def given(prefix, config):
        nonlocal flags
        for field in dataclasses.fields(config):
            value, flag = getattr(config, field.name), f"--{prefix}{field.name}".replace("_", "-")
            if dataclasses.is_dataclass(value):
                given(f"{prefix}{field.name}.", value)  # a nested config: dotted flags
                continue
            flags += 1
            if isinstance(value, dict):
                items = (f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in value.items())
                argv.extend([flag, *items] if value else [])
            elif isinstance(value, list):
                argv.extend([flag, *map(str, value)] if value else [])
            else:
                argv.extend([flag, "none" if value is None else str(value)])

    given("", base)
    assert flags >= len(dataclasses.fields(schema))
    empty = dataclasses.replace(
        base,
        **{
            f.name: type(getattr(base, f.name))()
            for f in dataclasses.fields(schema)
            if isinstance(getattr(base, f.name), (list, dict))
        },
    )
    assert resolve_config(schema, empty, parser.parse_args(argv)) == base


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


def _documented_commands(command: str):
    """(argv, run folder) of each one-line ``command`` in the docs and results READMEs whose ``--out`` is a
    committed run folder (with its config.json)."""
    import re
    import shlex
    from pathlib import Path

    root = Path(__file__).parents[1]
    found = {}
    for page in [root / "README.md", *root.glob("docs/*.md"), *root.glob("results/**/README.md")]:
        for match in re.finditer(rf"{command} ([^`\n\\]*)(?:`|\n)", page.read_text()):  # not continued
            argv = shlex.split(match.group(1).split("#")[0])
            out = argv[argv.index("--out") + 1] if "--out" in argv[:-1] else None
            if out and (root / out / "config.json").exists():
                found[" ".join(argv)] = (argv, root / out)
    return list(found.values())


def test_each_documented_training_command_still_makes_its_committed_run(monkeypatch):
    """A committed run resumes only under its own settings: each documented vt-train-policy command line with
    a committed ``--out`` resolves, through the flags generated from TrpoConfig, to that folder's config.json
    (where it runs aside: a run may move)."""
    import sims.train_policy
    from vt_drake.rl.trpo import WHERE_IT_RUNS, TrpoConfig
    from vt_drake.run_config import DERIVED, plain

    def settings(config):  # what the guard compares: not where it runs
        return {k: v for k, v in plain(config).items() if k not in WHERE_IT_RUNS}

    made = []
    monkeypatch.setattr(sims.train_policy, "train_policy", lambda config, **_: made.append(config))
    commands = _documented_commands("vt-train-policy")
    for argv, folder in commands:
        sims.train_policy.main(argv)
        saved = {k: v for k, v in json.loads((folder / "config.json").read_text()).items() if k not in DERIVED}
        assert settings(made[-1]) == settings(load_config(TrpoConfig, saved)), folder
    assert len(commands) >= 4
