"""Run configs: typed dataclasses (``TrpoConfig``, ``TrainConfig``, ``AblationConfig``, ...) read with
Drake's ``yaml_load_typed`` (unknown keys are errors, missing ones keep their defaults), and the settings
guard of a run folder.

A config class may declare ``LIMITS`` (a ClassVar: setting: "a whole number >= 1", ">= 0", "> 0", "a seed",
or a tuple of the allowed values), which ``load_config`` checks whatever the settings come from (a preset,
a file, a command line); a list or dict setting's limit holds for each of its values.

A run folder's ``config.json`` holds the resolved settings of the run that wrote it. ``guard_run`` reads
it back into the dataclass (a setting added since the folder was written takes its default, so an older
folder resumes), compares it with the rerun's, and names any setting that differs: a folder never mixes
two runs. A folder whose settings match is left as it is, so a rerun that has nothing to do changes no
file.
"""

import dataclasses
import inspect
import json
import math
import re
from pathlib import Path

import yaml

DERIVED = ("representation_sha256",)  # keys a run folder's config.json holds beside the settings


def plain(config) -> dict:
    """A config dataclass as JSON-ready data (tuples as lists, as they come back from a file)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


def load_config(schema, data: dict | str):
    """An instance of the dataclass ``schema`` from ``data`` (a dict, or YAML/JSON text), nested configs
    included: unknown keys are errors naming the key, missing keys keep the dataclass's defaults."""
    from pydrake.common.yaml import yaml_load_typed

    text = data if isinstance(data, str) else yaml.safe_dump(data)
    config = yaml_load_typed(schema=schema, data=text, retain_map_defaults=False)  # a dict given is the dict
    check_limits(config)
    return config


class _StrictLoader(yaml.SafeLoader):
    """YAML as Drake's loader reads it (its own ``!Tag`` variants as plain nodes), with no duplicate key
    and no tag that constructs an object (``!!python/...``): what ``strict_yaml`` reads (Drake's loader
    and PyYAML's safe_load alike take the last of two duplicate keys)."""


def _node(loader, node, deep=True):
    if isinstance(node, yaml.MappingNode):
        seen = set()
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=True)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}", key_node.start_mark)
            seen.add(key)
        return loader.construct_mapping(node, deep=deep)
    if isinstance(node, yaml.SequenceNode):
        return loader.construct_sequence(node, deep=deep)
    return loader.construct_scalar(node)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _node)
_StrictLoader.add_multi_constructor("!", lambda loader, suffix, node: _node(loader, node))


def strict_yaml(text: str):
    """YAML text as plain values (``_StrictLoader``), or a ValueError saying where it is not YAML, has a
    duplicate key or a tag that would construct an object."""
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 (a SafeLoader: no tag constructs an object)
    except yaml.YAMLError as error:
        raise ValueError(" ".join(str(error).split())) from None


SEED_LIMIT = 2**31  # seeds are Drake RandomGenerator and NumPy seeds: 0 <= seed < 2^31
LIMIT_TESTS = {
    "a whole number >= 0": lambda v: isinstance(v, int) and v >= 0,
    "a whole number >= 1": lambda v: isinstance(v, int) and v >= 1,
    "a number >= 0": lambda v: math.isfinite(v) and v >= 0,  # finite: inf and NaN are not settings
    "a number > 0": lambda v: math.isfinite(v) and v > 0,
    f"a seed (a whole number, 0 <= seed < {SEED_LIMIT})": lambda v: isinstance(v, int) and 0 <= v < SEED_LIMIT,
}
NATURAL, COUNT, NON_NEGATIVE, POSITIVE, SEED = LIMIT_TESTS  # the names LIMITS use


def check_limits(config, prefix: str = "") -> None:
    """Raises a ValueError naming the first setting of ``config`` (nested configs included, as a dotted key)
    outside its class's ``LIMITS``."""
    limits = getattr(type(config), "LIMITS", {})
    for field in dataclasses.fields(config):
        value, key = getattr(config, field.name), prefix + field.name
        if dataclasses.is_dataclass(value):
            check_limits(value, key + ".")
            continue
        limit = limits.get(field.name)
        if limit is None or value is None:
            continue
        values = value.values() if isinstance(value, dict) else [value]
        values = [v for item in values for v in (item if isinstance(item, (list, tuple)) else [item])]
        for item in values:
            good = item in limit if isinstance(limit, tuple) else LIMIT_TESTS[limit](item)
            if not good:
                what = f"one of {', '.join(limit)}" if isinstance(limit, tuple) else limit
                raise ValueError(f"setting {key}: {item!r} is not {what}")


def field_notes(cls) -> dict[str, str]:
    """Each field's comment in the class source (on its line, or the lines just above it)."""
    notes, pending = {}, []
    for line in inspect.getsource(cls).splitlines():
        stripped = line.strip()
        if stripped.startswith("#"):
            pending.append(stripped.lstrip("# "))
            continue
        match = re.match(r"\s+(\w+)\s*:[^=]*(?:=.*?)?(?:#\s*(.*))?$", line)
        if match and not stripped.startswith(("def ", "@", '"""')):
            notes[match.group(1)] = " ".join([*pending, match.group(2) or ""]).strip()
        pending = []
    return notes


PRESETS = Path(__file__).with_name("presets.yaml")


def load_presets(schema, family: str) -> dict:
    """The named presets of one family of ``presets.yaml`` (``representation``, ``policy``, ``ablation``,
    ``transfer``), each an instance of ``schema`` read by ``load_config``."""
    import yaml

    presets = yaml.safe_load(PRESETS.read_text())[family]
    return {name: load_config(schema, settings) for name, settings in presets.items()}


def guard_run(folder, config, kind: str, ignored=frozenset(), extra: dict | None = None) -> None:
    """Writes ``folder/config.json`` (``plain(config)`` with ``extra``) for a new run; for a folder that
    holds one, reads its settings back (``load_config``: defaults for keys it lacks) and raises a
    ValueError naming each one that differs from ``config``'s, but the ``ignored`` (where it runs, rows
    that may be added; a callable: of the saved settings). Matching settings leave the file as it is."""
    check_limits(config)
    folder, wanted = Path(folder), {**plain(config), **(extra or {})}
    saved = folder / "config.json"
    if saved.exists():
        raw = json.loads(saved.read_text())
        names = {field.name for field in dataclasses.fields(config)}
        before = {k: v for k, v in raw.items() if k not in names}  # extra keys, as saved
        before.update(plain(load_config(type(config), {k: v for k, v in raw.items() if k in names})))
        skip = ignored(raw) if callable(ignored) else ignored
        changed = sorted(k for k, v in before.items() if wanted.get(k) != v and k not in skip)
        if changed:
            settings = ", ".join(changed)
            raise ValueError(f"{folder}: holds a {kind} run with other settings ({settings}); use another --out")
        return
    folder.mkdir(parents=True, exist_ok=True)
    saved.write_text(json.dumps(wanted, indent=1))
