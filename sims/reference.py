"""Writes docs/reference-generated.md from the code itself: ``python -m sims.reference``.

The station's exported ports (``STATION_PORTS``, with each port's kind and size from the built diagram), the
MCAP topics (``recording.topics.TOPICS``: schema, default rate, source ports, fields) and every config
dataclass's fields (type, default and the comment beside it in the source). ``tests/test_reference.py``
checks that the committed page is what this writes, so it cannot drift from the code.
"""

import dataclasses
import inspect
import sys
from pathlib import Path

from pydrake.systems.framework import PortDataType

OUT = Path(__file__).resolve().parents[1] / "docs" / "reference-generated.md"


def _ports(hardware: bool = False) -> list[str]:
    """The station's ports, or (``hardware``) the hardware station's (vt_drake/hardware.py)."""
    from vt_drake.scenario import load_scenario
    from vt_drake.station import STATION_PORTS, build_station

    if hardware:
        from pydrake.lcm import DrakeLcm

        from vt_drake.hardware import HARDWARE_PORTS, build_hardware_station

        table, diagram = HARDWARE_PORTS, build_hardware_station(load_scenario("square"), DrakeLcm("memq://")).diagram
    else:
        table, diagram = STATION_PORTS, build_station(load_scenario("square")).diagram
    rows = ["| port | direction | kind |", "|---|---|---|"]
    for direction, names in table.items():
        for name in names:
            port = diagram.GetInputPort(name) if direction == "inputs" else diagram.GetOutputPort(name)
            vector = port.get_data_type() == PortDataType.kVectorValued
            kind = f"vector of {port.size()}" if vector else "abstract value"
            rows.append(f"| `{name}` | {direction[:-1]} | {kind} |")
    return rows


def _topics() -> list[str]:
    from vt_drake.recording.topics import SCENE_TOPIC, TOPICS

    rows = ["| topic | schema | default rate (Hz) | from station ports | fields |", "|---|---|---|---|---|"]
    for topic in TOPICS:
        fields = ", ".join(topic.json_schema["properties"]) if topic.json_schema else "(protobuf)"
        optional = " (when the loop has it)" if topic.optional else ""
        optional += "" if topic.default else " (off unless the scenario names it)"
        optional += " (the simulator's truth: not on hardware)" if topic.truth else ""
        ports = ", ".join(f"`{p}`" for p in topic.ports)
        rows.append(f"| `{topic.name}`{optional} | `{topic.schema_name}` | {topic.rate:g} | {ports} | {fields} |")
    rows.append(
        f"| `{SCENE_TOPIC}` | `foxglove.SceneUpdate` | once per episode | the station's geometry | (protobuf) |"
    )
    return rows


def _default_text(value) -> str:
    """A default as text: our dataclasses by name, Drake's structs as their YAML on one line."""
    if dataclasses.is_dataclass(value):
        return f"`{type(value).__name__}()`"
    if " object at 0x" in repr(value):  # a Drake struct (UniformVector, CameraConfig, ...): its YAML
        from pydrake.common.yaml import yaml_dump_typed

        return "`" + " ".join(yaml_dump_typed(value).split()) + "`"
    return repr(value)


def _dataclass(cls) -> list[str]:
    from vt_drake.run_config import field_notes

    comments = field_notes(cls)
    doc = inspect.getdoc(cls) or ""
    doc = "" if doc.startswith(f"{cls.__name__}(") else doc.split("\n\n")[0]  # dataclass's own signature: none
    rows = [f"### `{cls.__module__}.{cls.__name__}`", "", *([doc, ""] if doc else [])]
    rows += ["| field | type | default | note |", "|---|---|---|---|"]
    for field in dataclasses.fields(cls):
        if field.default is not dataclasses.MISSING:
            default = repr(field.default)
        elif field.default_factory is not dataclasses.MISSING:
            default = _default_text(field.default_factory())
        else:
            default = "(required)"
        kind = field.type if isinstance(field.type, str) else getattr(field.type, "__name__", str(field.type))
        note = comments.get(field.name, "").replace("|", "\\|")
        rows.append(f"| `{field.name}` | `{kind}` | {default.replace('|', chr(92) + '|')} | {note} |")
    return [*rows, ""]


def _configs() -> list[str]:
    from vt_drake import scenario
    from vt_drake.experiments.ablation import AblationConfig
    from vt_drake.experiments.transfer import TransferConfig
    from vt_drake.learning.locator_training import LocatorTrainConfig
    from vt_drake.learning.train import TrainConfig
    from vt_drake.rl.trpo import TrpoConfig

    ours = [c for _, c in inspect.getmembers(scenario, dataclasses.is_dataclass) if c.__module__ == scenario.__name__]
    ours.sort(key=lambda c: inspect.getsourcelines(c)[1])  # in the file's order
    rows = ["## The scenario (`scenario.py`; YAML keys are the field names)", ""]
    for cls in ours:
        rows += _dataclass(cls)
    rows += ["## Run configs", ""]
    for cls in (TrainConfig, LocatorTrainConfig, TrpoConfig, AblationConfig, TransferConfig):
        rows += _dataclass(cls)
    return rows


def page() -> str:
    lines = [
        "# Reference, generated from the code",
        "",
        "Written by `python -m sims.reference` (do not edit: `tests/test_reference.py` compares). The",
        "hand-written reference, with units and frames: `docs/reference.md`.",
        "",
        "## Station ports (`station.STATION_PORTS`)",
        "",
        *_ports(),
        "",
        "## Hardware station ports (`hardware.HARDWARE_PORTS`; `task.peg_in_hole` too with a calibrated hole)",
        "",
        *_ports(hardware=True),
        "",
        "## MCAP topics (`recording/topics.py`)",
        "",
        *_topics(),
        "",
        *_configs(),
    ]
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    OUT.write_text(page())
    print(f"-> {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
