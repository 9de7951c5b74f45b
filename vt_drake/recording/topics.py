"""The data contract of a log: every topic, its schema, rate and source port.

Timestamps are simulation time in nanoseconds. Convention: a message stamped
t reflects the Context at t *before* the events of t, i.e. what the policy
observes when it decides at t. Two exceptions, both stamped with the time the
value belongs to: ``/policy/action`` (and ``/policy/features``) at t is what
the policy decided at t (read one control period later, once the decision is
in the state), and ``/ft/wrench``
samples are written in batches from the F/T window, each stamped with the
time its sample was taken (one ``ft.period`` before the window's next update).

Images use Foxglove's protobuf schemas (``foxglove.RawImage``, and
``foxglove.FrameTransforms`` for ``/tf``) so Foxglove shows them; our own
messages are JSON with the JSON Schemas below (Foxglove plots them).
"""

import dataclasses
import json
import math

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2

IMAGE_ENCODINGS = {"camera.rgb": ("rgb8", 3), "camera.depth": ("32FC1", 4), "camera.label": ("16UC1", 2)}


def _vector(n, description):
    return {"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n, "description": description}


def _object(description, **properties):
    return {
        "type": "object",
        "description": description,
        "properties": properties,
        "required": list(properties),
    }


@dataclasses.dataclass(frozen=True)
class Topic:
    name: str
    ports: tuple[str, ...]  # closed-loop output ports it reads
    rate: float  # Hz, default
    schema_name: str
    json_schema: dict | None = None  # None: a protobuf (Foxglove) schema
    optional: bool = False  # recorded only when the loop has its ports (a policy that outputs them)
    default: bool = True  # recorded unless the scenario's recording.topics turns it off (False: only when on)
    truth: bool = False  # the simulator's truth: a hardware loop (vt_drake/hardware.py) has no port for it


TOPICS = (
    Topic("/camera/rgb", ("camera.rgb",), 20.0, "foxglove.RawImage"),
    # Depth and labels are not what a robot senses: the dataset renders them offline from the logged poses
    # (station.CameraFromLog); `recording.topics: {/camera/depth: {}}` records them live as well.
    Topic("/camera/depth", ("camera.depth",), 20.0, "foxglove.RawImage", default=False),
    Topic("/camera/label", ("camera.label",), 20.0, "foxglove.RawImage", default=False),
    Topic(
        "/ft/wrench",
        ("ft.window",),
        1000.0,
        "vt_drake.Wrench",
        _object(
            "Contact wrench on the peg about the sensor frame S, in S, weight removed",
            force=_vector(3, "N"),
            torque=_vector(3, "N m"),
        ),
    ),
    Topic(
        "/robot/joint_states",
        ("robot.joint_state",),
        200.0,
        "vt_drake.JointState",
        _object("iiwa joints 1..7", position=_vector(7, "rad"), velocity=_vector(7, "rad/s")),
    ),
    Topic(
        "/robot/ee",
        ("robot.ee_pose", "robot.ee_velocity"),
        200.0,
        "vt_drake.EndEffector",
        _object(
            "Peg tip E in the world frame W",
            position=_vector(3, "m, p_WE"),
            orientation=_vector(4, "quaternion w x y z, R_WE"),
            linear_velocity=_vector(3, "m/s, v_WE"),
            angular_velocity=_vector(3, "rad/s, w_WE"),
        ),
    ),
    Topic(
        "/control/desired",
        ("control.desired_state",),
        200.0,
        "vt_drake.DesiredState",
        _object(
            "Interpolated reference of the peg tip, W",
            position=_vector(3, "m"),
            velocity=_vector(3, "m/s"),
            acceleration=_vector(3, "m/s^2"),
        ),
    ),
    Topic(
        "/control/torque",
        ("control.torque", "control.saturated"),
        200.0,
        "vt_drake.JointTorque",
        _object(
            "Commanded joint torques",
            torque=_vector(7, "N m"),
            saturation={
                "type": "number",
                "description": "1 - s: share of the task torque cut to stay within the effort limits (0: none)",
            },
        ),
    ),
    Topic(
        "/policy/action",
        ("policy.action",),
        20.0,
        "vt_drake.Action",
        _object("Peg-tip displacement commanded by the policy, W", delta=_vector(3, "m")),
    ),
    Topic(
        "/policy/features",
        ("policy.features",),
        20.0,
        "vt_drake.Features",
        _object(
            "The learned policy's input: the frozen encoder's representation z of the step's observation",
            z={"type": "array", "items": {"type": "number"}, "description": "unitless features"},
        ),
        optional=True,
    ),
    Topic(
        "/task/reward",
        ("task.reward",),
        20.0,
        "vt_drake.Reward",
        _object("Staged reward", reward={"type": "number"}),
        truth=True,
    ),
    Topic(
        "/task/stage",
        ("task.stage",),
        20.0,
        "vt_drake.Stage",
        _object(
            "Furthest stage so far: 0 failed, 1 touched, 2 inserted, 3 completed",
            stage={"type": "integer"},
            name={"type": "string"},
        ),
        truth=True,
    ),
    Topic(
        "/task/peg_in_hole",
        ("task.peg_in_hole",),
        20.0,
        "vt_drake.PegInHole",
        _object(
            "Peg tip in the hole frame H (rim centre, z up)",
            position=_vector(3, "m, p_HE"),
            orientation=_vector(4, "quaternion w x y z, R_HE"),
        ),
        truth=True,  # on hardware: from the calibrated hole, where the scenario has one
    ),
    Topic(
        "/task/contact",
        ("task.contact",),
        200.0,
        "vt_drake.Contact",
        _object("Ground truth: the peg touches anything (plant contact results)", contact={"type": "boolean"}),
        truth=True,
    ),
    Topic("/tf", ("plant.body_poses",), 20.0, "foxglove.FrameTransforms", truth=True),
    # Recorded only while the scenario enables the perturbation (recorder.topic_rates).
    Topic(
        "/perturbation/occlusion",
        ("perturbation.occluded",),
        20.0,
        "vt_drake.Occlusion",
        _object("The camera image the policy sees is occluded (perturbations.occlusion)", occluded={"type": "boolean"}),
    ),
    Topic(
        "/perturbation/push",
        ("perturbation.push_force",),
        200.0,
        "vt_drake.Push",
        _object("External force on the pushed body (perturbations.push), 0 between pushes", force=_vector(3, "N, W")),
    ),
)
PERTURBATION_TOPICS = {"/perturbation/occlusion": "occlusion", "/perturbation/push": "push"}
TOPIC_BY_NAME = {t.name: t for t in TOPICS}
STAGE_NAMES = ("failed", "touched", "inserted", "completed")


def file_descriptor_set(message_class) -> bytes:
    """The protobuf schema data MCAP wants: the message's file and its dependencies."""
    files, seen = descriptor_pb2.FileDescriptorSet(), set()

    def add(file_descriptor):
        if file_descriptor.name in seen:
            return
        seen.add(file_descriptor.name)
        for dependency in file_descriptor.dependencies:
            add(dependency)
        proto = descriptor_pb2.FileDescriptorProto()
        file_descriptor.CopyToProto(proto)
        files.file.append(proto)

    add(message_class.DESCRIPTOR.file)
    return files.SerializeToString()


PROTOBUF_CLASSES = {
    "foxglove.RawImage": RawImage,
    "foxglove.FrameTransforms": FrameTransforms,
    "foxglove.SceneUpdate": SceneUpdate,
}
# The scene's geometry, once per episode at its start (``encode_scene``), so that Foxglove's 3D panel shows
# the arm, the peg and the box on the /tf frames; not a periodic topic of TOPICS.
SCENE_TOPIC = "/scene"


def _stamp(message_timestamp, time_ns: int):
    message_timestamp.seconds, message_timestamp.nanos = divmod(time_ns, 1_000_000_000)


def encode_image(port_name: str, image, time_ns: int, frame_id: str = "camera") -> bytes:
    encoding, size = IMAGE_ENCODINGS[port_name]
    data = np.ascontiguousarray(image.data)
    message = RawImage(frame_id=frame_id, width=image.width(), height=image.height(), encoding=encoding)
    message.step = image.width() * size
    message.data = data.tobytes()
    _stamp(message.timestamp, time_ns)
    return message.SerializeToString()


def encode_transforms(poses, names, time_ns: int) -> bytes:
    message = FrameTransforms()
    for index, name in names.items():
        X = poses[index]
        transform = message.transforms.add(parent_frame_id="world", child_frame_id=name)
        _stamp(transform.timestamp, time_ns)
        p = X.translation()
        q = X.rotation().ToQuaternion()
        transform.translation.x, transform.translation.y, transform.translation.z = p
        transform.rotation.w, transform.rotation.x, transform.rotation.y, transform.rotation.z = q.wxyz()
    return message.SerializeToString()


def encode_scene(geometries: list[dict], time_ns: int) -> bytes:
    """A ``foxglove.SceneUpdate``: one entity per body, on the body's /tf frame, with a primitive per visual
    geometry (``station.scene_geometry``: cylinders, spheres and boxes as such, convex shapes as triangles)."""
    message = SceneUpdate()
    entities = {}
    for g in geometries:
        if g["body"] not in entities:
            entity = message.entities.add(frame_id=g["body"], id=g["body"], frame_locked=True)
            _stamp(entity.timestamp, time_ns)
            entities[g["body"]] = entity
        entity = entities[g["body"]]
        kind = {
            "cylinder": entity.cylinders,
            "sphere": entity.spheres,
            "box": entity.cubes,
            "triangles": entity.triangles,
        }
        primitive = kind[g["shape"]].add()
        p, q = g["pose"][:3], g["pose"][3:]
        primitive.pose.position.x, primitive.pose.position.y, primitive.pose.position.z = p
        o = primitive.pose.orientation
        o.w, o.x, o.y, o.z = q
        primitive.color.r, primitive.color.g, primitive.color.b, primitive.color.a = g["rgba"]
        if g["shape"] == "triangles":
            for vertex in g["vertices"]:
                point = primitive.points.add()
                point.x, point.y, point.z = vertex
        else:
            primitive.size.x, primitive.size.y, primitive.size.z = g["size"]
    return message.SerializeToString()


def encode_json(payload: dict, topic: str) -> bytes:
    """Compact JSON. A non-finite number (which JSON cannot hold) is an error naming the topic and field."""
    try:
        return json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
    except ValueError:
        for field, value in payload.items():
            numbers = value if isinstance(value, list) else [value]
            if not all(math.isfinite(x) for x in numbers if isinstance(x, float)):
                raise ValueError(
                    f"{topic}: field {field!r} is not finite ({value}); JSON cannot record NaN or inf"
                ) from None
        raise


def json_payload(topic: str, values) -> dict:
    """Our messages from the source ports' values (in ``Topic.ports`` order)."""
    if topic == "/robot/joint_states":
        x = values[0]
        return {"position": x[:7].tolist(), "velocity": x[7:].tolist()}
    if topic == "/robot/ee":
        pose, velocity = values
        return {
            "position": pose[:3].tolist(),
            "orientation": pose[3:].tolist(),
            "linear_velocity": velocity[:3].tolist(),
            "angular_velocity": velocity[3:].tolist(),
        }
    if topic == "/control/desired":
        x = values[0]
        return {"position": x[:3].tolist(), "velocity": x[3:6].tolist(), "acceleration": x[6:].tolist()}
    if topic == "/control/torque":
        return {"torque": values[0].tolist(), "saturation": float(values[1][0])}
    if topic == "/policy/action":
        return {"delta": values[0].tolist()}
    if topic == "/policy/features":
        return {"z": values[0].tolist()}
    if topic == "/task/reward":
        return {"reward": float(values[0][0])}
    if topic == "/task/stage":
        stage = int(values[0][0])
        return {"stage": stage, "name": STAGE_NAMES[stage]}
    if topic == "/task/contact":
        return {"contact": bool(values[0][0])}
    if topic == "/perturbation/occlusion":
        return {"occluded": bool(values[0][0])}
    if topic == "/perturbation/push":
        return {"force": values[0].tolist()}
    if topic == "/task/peg_in_hole":
        x = values[0]
        return {"position": x[:3].tolist(), "orientation": x[3:].tolist()}
    raise KeyError(topic)
