"""A collection's manifest: one JSON row per recorded episode (``manifest.jsonl``), what collection appends
(``dataset.collect``) and the training view reads (``dataset.training``)."""

import json
from pathlib import Path

MANIFEST = "manifest.jsonl"


def read_manifest(folder) -> list[dict]:
    path = Path(folder) / MANIFEST
    if not path.exists():
        return []
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}:{number}: not a JSON manifest row ({e})") from None
    return rows
