"""Foxglove: every Foxglove-schema message of a recorded episode decodes with the foxglove-sdk package's own
schemas (the /scene geometry included), and the shipped layout names only topics and fields the log has."""

import json
import re
from pathlib import Path

import foxglove.messages as sdk
import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, json_format, message_factory
from mcap.reader import make_reader

from vt_drake.recording.topics import SCENE_TOPIC, TOPIC_BY_NAME

LAYOUT = Path(__file__).parents[1] / "models" / "foxglove" / "vt_drake_layout.json"


def sdk_message_class(name: str):
    """The protobuf class of the foxglove-sdk's schema ``name`` (its own FileDescriptorSet, not ours)."""
    schema = getattr(sdk, name.removeprefix("foxglove.")).get_schema()
    assert schema.name == name and schema.encoding == "protobuf"
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def test_every_foxglove_message_decodes_with_the_sdks_schemas(recorded):
    path, _ = recorded
    classes, counts = {}, {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if not schema.name.startswith("foxglove."):
                continue
            cls = classes.setdefault(schema.name, sdk_message_class(schema.name))
            decoded = cls.FromString(message.data)
            # Through the SDK schema's fields alone (a field it does not know would be dropped) and back: the
            # same bytes, so every byte is a field of the SDK's schema.
            again = json_format.ParseDict(json_format.MessageToDict(decoded), cls())
            assert again.SerializeToString() == message.data, channel.topic
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == SCENE_TOPIC:
                scene = decoded
    assert counts[SCENE_TOPIC] == 1 and counts["/tf"] > 1 and counts["/camera/rgb"] > 1
    bodies = {e.frame_id: e for e in scene.entities}
    assert {"peg", "box", "iiwa_link_7", "table_top"} <= set(bodies)
    peg = bodies["peg"].triangles[0]
    assert len(peg.points) % 3 == 0 and len(peg.points) >= 36  # a closed prism, triangulated
    z = np.array([p.z for p in peg.points])
    assert z.min() == 0.0 and z.max() > 0.07  # from the tool face to the tip (peg length 8 cm)


def test_the_layout_names_recorded_topics_and_fields():
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    used = [p["value"] for c in panels.values() for p in c.get("paths", [])]
    used += [c["imageMode"]["imageTopic"] for c in panels.values() if "imageMode" in c]
    used += [t for c in panels.values() for t in c.get("topics", {})]
    assert len(used) >= 10
    for path in used:
        topic, _, field = path.partition(".")
        assert topic == SCENE_TOPIC or topic in TOPIC_BY_NAME, path
        if field:
            name = re.sub(r"\[\d+\]$", "", field)
            assert name in TOPIC_BY_NAME[topic].json_schema["properties"], path

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)  # every panel placed once
