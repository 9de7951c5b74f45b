"""Run configs: typed dataclasses (``TrpoConfig``, ``TrainConfig``, ``AblationConfig``, ...) read with
Drake's ``yaml_load_typed`` (unknown keys are errors, missing ones keep their defaults), and the settings
guard of a run folder.

A run folder's ``config.json`` holds the resolved settings of the run that wrote it. ``guard_run`` reads
it back into the dataclass (a setting added since the folder was written takes its default, so an older
folder resumes), compares it with the rerun's, and names any setting that differs: a folder never mixes
two runs. A folder whose settings match is left as it is, so a rerun that has nothing to do changes no
file.
"""

import dataclasses
import json
from pathlib import Path

DERIVED = ("representation_sha256",)  # keys a run folder's config.json holds beside the settings


def plain(config) -> dict:
    """A config dataclass as JSON-ready data (tuples as lists, as they come back from a file)."""
    return json.loads(json.dumps(dataclasses.asdict(config)))


def load_config(schema, data: dict | str):
    """An instance of the dataclass ``schema`` from ``data`` (a dict, or YAML/JSON text), nested configs
    included: unknown keys are errors naming the key, missing keys keep the dataclass's defaults."""
    import yaml
    from pydrake.common.yaml import yaml_load_typed

    text = data if isinstance(data, str) else yaml.safe_dump(data)
    return yaml_load_typed(schema=schema, data=text, retain_map_defaults=False)  # a dict given is the dict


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
