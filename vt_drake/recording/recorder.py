"""McapRecorder: publishes the station's streams to an MCAP file (see topics.py)."""

import contextlib
import importlib.metadata
import json
import os
import platform
import subprocess
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer
from pydrake.systems.framework import LeafSystem, PortDataType

from vt_drake.events import due_but_not_dispatched
from vt_drake.recording.topics import (
    IMAGE_ENCODINGS,
    PERTURBATION_TOPICS,
    PROTOBUF_CLASSES,
    SCENE_TOPIC,
    TOPIC_BY_NAME,
    TOPICS,
    encode_image,
    encode_json,
    encode_transforms,
    file_descriptor_set,
    json_payload,
)
from vt_drake.scenario import Scenario, dump_scenario

NS = 1_000_000_000
EPISODE_GAP_NS = NS  # between episodes sharing one file
DECISIONS = ("/policy/action", "/policy/features")  # stamped with the policy step that decided them
# encode_json's bytes for a /ft/wrench sample (floats as repr, as json writes them), without its per-call cost
WRENCH_JSON = '{"force":[%r,%r,%r],"torque":[%r,%r,%r]}'


def topic_rates(scenario: Scenario) -> dict[str, float]:
    """Enabled topics and their rates (Hz) after the scenario's ``recording.topics`` overrides.

    Raises ValueError naming the key for an unknown topic or a rate the contract cannot record."""
    for name, override in scenario.recording.topics.items():
        if name not in TOPIC_BY_NAME:
            raise ValueError(f"recording.topics: unknown topic {name!r}; topics are {sorted(TOPIC_BY_NAME)}")
        if override.rate < 0:
            raise ValueError(f"recording.topics[{name!r}].rate must be >= 0")
    rates = {}
    for topic in TOPICS:
        override = scenario.recording.topics.get(topic.name)
        if not (override.enabled if override is not None else topic.default):
            continue
        perturbation = PERTURBATION_TOPICS.get(topic.name)
        if perturbation is not None and not getattr(scenario.perturbations, perturbation).enabled:
            continue  # a perturbation that is off records nothing
        rates[topic.name] = override.rate if override is not None and override.rate > 0 else topic.rate
    if "/ft/wrench" in rates and (scenario.ft.period * rates["/ft/wrench"] > 1 + 1e-9):
        raise ValueError("recording.topics['/ft/wrench'].rate: above the F/T rate 1/ft.period")
    for name in DECISIONS:
        if name in rates and abs(rates[name] * scenario.control.policy_period - 1) > 1e-9:
            raise ValueError(f"recording.topics['{name}'].rate: decisions are recorded once per policy step")
    return rates


class McapSink:
    """The open file a McapRecorder writes into, episode by episode.

    Not state of the simulation: it is where publish events send their
    messages. ``begin_episode`` shifts the log time of the next episode so
    that several episodes can share a file in time order.
    """

    def __init__(self, path: Path, scenario: Scenario, overwrite: bool = False, chunk_size: int = 1 << 20):
        path = Path(path)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path}: exists; pass overwrite=True (--overwrite) to replace it")
        path.parent.mkdir(parents=True, exist_ok=True)
        # The log is written beside ``path`` and moved there when it is closed, unless an episode ended in an
        # error (a run that failed: bad input found at run time, a solver failure): then it goes beside as
        # <stem>.failed.mcap, so that nothing recorded is lost and ``path`` never holds a failed run, nor
        # loses the log it held (--overwrite replaces it only with a complete one). An interrupted run
        # (Ctrl-C, SIGTERM) is complete up to the interruption: it goes to ``path``.
        self.path = path
        self._writing = path.with_name(f".{path.name}.{os.getpid()}.partial")
        self._failed = False
        self._file = open(self._writing, "wb")  # noqa: SIM115 (closed by close())
        # Chunk CRCs (the default) and the data section's, which also covers the metadata, schemas and channels.
        self._writer = Writer(
            self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True
        )
        self._writer.start(profile="", library="vt_drake")
        self._channels = {}
        self.time_offset_ns = 0
        self._episodes = 0
        self._episode_start = None
        self._bodies_described = False
        self._last_time_ns = 0
        self._writer.add_metadata("vt_drake", run_metadata(scenario))

    def _channel(self, name: str) -> int:
        """The topic's channel, registered with its schema on its first message (an optional topic
        whose ports the loop lacks never gets an empty channel)."""
        if name not in self._channels:
            topic = TOPIC_BY_NAME[name]
            if topic.json_schema is None:
                schema = self._writer.register_schema(
                    topic.schema_name, "protobuf", file_descriptor_set(PROTOBUF_CLASSES[topic.schema_name])
                )
                encoding = "protobuf"
            else:
                schema = self._writer.register_schema(
                    topic.schema_name, "jsonschema", json.dumps(topic.json_schema).encode()
                )
                encoding = "json"
            self._channels[name] = self._writer.register_channel(name, encoding, schema)
        return self._channels[name]

    def write(self, topic: str, time_ns: int, data: bytes) -> None:
        log_time = self.time_offset_ns + time_ns
        self._last_time_ns = max(self._last_time_ns, log_time)
        self._writer.add_message(self._channel(topic), log_time=log_time, data=data, publish_time=log_time)

    def write_scene(self, data: bytes) -> None:
        """The episode's scene geometry (``topics.encode_scene``) at its start, on ``/scene``."""
        if SCENE_TOPIC not in self._channels:
            schema = self._writer.register_schema(
                "foxglove.SceneUpdate", "protobuf", file_descriptor_set(PROTOBUF_CLASSES["foxglove.SceneUpdate"])
            )
            self._channels[SCENE_TOPIC] = self._writer.register_channel(SCENE_TOPIC, "protobuf", schema)
        time_ns = self.time_offset_ns
        self._last_time_ns = max(self._last_time_ns, time_ns)
        self._writer.add_message(self._channels[SCENE_TOPIC], log_time=time_ns, data=data, publish_time=time_ns)

    def describe_bodies(self, body_names: dict[int, str]) -> None:
        """Writes, once, which body index (= render label id) each /tf frame name is."""
        if not self._bodies_described:
            self._writer.add_metadata("bodies", {name: str(index) for index, name in body_names.items()})
            self._bodies_described = True

    def begin_episode(self, seed: int) -> None:
        if self._episode_start is not None:
            raise RuntimeError("begin_episode: the previous episode was not ended")
        self.time_offset_ns = self._last_time_ns + EPISODE_GAP_NS if self._episodes else 0
        self._episode_start = (self.time_offset_ns, seed)

    def end_episode(self, **outcome) -> None:
        start, seed = self._episode_start
        record = {"index": str(self._episodes), "seed": str(seed), "start_ns": str(start)}
        record["end_ns"] = str(self._last_time_ns)
        record.update({k: str(v) for k, v in outcome.items()})
        interrupted = str(outcome.get("error", "")).startswith(("KeyboardInterrupt", "Terminated"))
        self._failed = self._failed or (outcome.get("outcome") == "error" and not interrupted)
        self._writer.add_metadata(f"episode.{self._episodes}", record)
        self._episodes += 1
        self._episode_start = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        """Finalises the file (summary, indexes); safe to call twice."""
        if self._file.closed:
            return
        if self._episode_start is not None:
            self.end_episode(outcome="interrupted")
        self._writer.finish()
        self._file.close()
        if self._failed:
            self.path = self.path.with_suffix(".failed.mcap")
        os.replace(self._writing, self.path)


def run_metadata(scenario: Scenario) -> dict[str, str]:
    """Resolved scenario, seed, package versions and git commit, as MCAP metadata."""
    versions = {}
    for package in ("drake", "torch", "numpy", "mcap", "opencv-python-headless", "vt_drake"):
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            versions[f"version.{package}"] = importlib.metadata.version(package)
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent, check=False
    ).stdout.strip()
    return {
        "scenario": dump_scenario(scenario),
        "seed": str(scenario.random_seed),
        "python": platform.python_version(),
        "git_commit": commit or "unknown",
        **versions,
    }


class McapRecorder(LeafSystem):
    """Publish-only system: each enabled topic is a periodic publish event.

    Input ports are named after the closed-loop outputs they record (see
    ``topics.TOPICS``); ``build_closed_loop(..., record=True)`` wires them.
    Messages go to ``sink`` (an ``McapSink``) when one is attached; the
    system has no state. Image ports are only evaluated (rendered) on their
    own topic's events. ``/ft/wrench`` is written from the F/T window every
    ``batch`` samples (fewer than the window holds), each sample stamped
    with its own time, so no sample is missed or duplicated.

    | port                 | dir | size / type          | units          | frame |
    |----------------------|-----|----------------------|----------------|-------|
    | camera.rgb/.depth/.label | in | images            | 0-255, m, ids  | camera |
    | ft.window            | in  | 6·W                  | N, N·m         | S     |
    | robot.joint_state    | in  | 14                   | rad, rad/s     | joints |
    | robot.ee_pose / ee_velocity | in | 7 / 6          | m, quat / m/s, rad/s | W |
    | control.desired_state / control.torque | in | 9 / 7 | m, m/s, m/s² / N·m | W / joints |
    | policy.action        | in  | 3                    | m              | W     |
    | policy.features      | in  | z_dim (when the policy outputs it) | — | —  |
    | task.reward / stage / peg_in_hole | in | 1 / 1 / 7 | —, code, m+quat | H |
    | plant.body_poses     | in  | abstract             | m              | W     |
    """

    def __init__(self, ports: dict, scenario: Scenario, body_names: dict[int, str], scene: bytes | None = None):
        """``ports``: output port by name, for every port the enabled topics read; ``scene``: the scene's
        geometry (``topics.encode_scene``), written at each episode's start."""
        super().__init__()
        self.sink = None
        self.scene = scene
        self._rates = topic_rates(scenario)
        self.body_names = dict(body_names)
        self._policy_period = scenario.control.policy_period
        self._ft_period = scenario.ft.period
        self._ft_window = scenario.ft.window
        # /ft/wrench: every `decimation`-th sample, written in batches of `batch` samples,
        # read before the window (of `ft.window` samples) has rolled over.
        self._ft_decimation = max(1, round(1.0 / (self._rates.get("/ft/wrench", 1.0) * self._ft_period)))
        self._ft_batch = self._ft_decimation * max(1, (self._ft_window - 1) // self._ft_decimation)
        self._inputs = {}
        self._events = {}  # topic -> (period, handler)
        clocks = {}  # (period, offset) -> the handlers of the topics on it, in TOPICS order
        for topic in TOPICS:
            if topic.name not in self._rates:
                continue
            if (topic.optional or topic.truth) and not all(p in ports for p in topic.ports):
                del self._rates[topic.name]
                continue
            for port_name in topic.ports:
                if port_name in self._inputs:
                    continue
                source = ports[port_name]
                if source.get_data_type() == PortDataType.kVectorValued:
                    self._inputs[port_name] = self.DeclareVectorInputPort(port_name, source.size())
                else:
                    self._inputs[port_name] = self.DeclareAbstractInputPort(port_name, source.Allocate())
            period, offset, handler = self._schedule(topic.name, 1.0 / self._rates[topic.name])
            self._events[topic.name] = (period, handler)
            clocks.setdefault((period, offset), []).append(handler)
        for (period, offset), handlers in clocks.items():  # one event a clock: one Python call for its topics
            self.DeclarePeriodicPublishEvent(period, offset, self._each(handlers))

    @staticmethod
    def _each(handlers):
        def publish(context):
            for handler in handlers:
                handler(context)

        return publish

    def _schedule(self, topic: str, period: float):
        if topic == "/ft/wrench":
            # Offsets stay 0: Drake can skip a periodic event whose offset makes its
            # times land a rounding error away from the 1 ms plant steps.
            return self._ft_batch * self._ft_period, 0.0, self._publish_wrench
        if topic in DECISIONS:
            return period, 0.0, lambda context: self._publish_decision(topic, context)
        return period, 0.0, lambda context: self._publish(topic, context)

    def _value(self, port_name, context):
        return self._inputs[port_name].Eval(context)

    def _publish(self, topic, context, stamp_shift=0.0):
        if self.sink is None:
            return
        time_ns = round((context.get_time() + stamp_shift) * NS)
        stamp_ns = self.sink.time_offset_ns + time_ns  # the message's own stamp is its log time
        ports = TOPIC_BY_NAME[topic].ports
        if ports[0] in IMAGE_ENCODINGS:
            data = encode_image(ports[0], self._value(ports[0], context), stamp_ns)
        elif topic == "/tf":
            data = encode_transforms(self._value(ports[0], context), self.body_names, stamp_ns)
        else:
            values = [self._value(p, context) for p in ports]
            data = encode_json(json_payload(topic, values), topic)
        self.sink.write(topic, time_ns, data)

    def _publish_decision(self, topic, context, final: bool = False):
        """At t, what was decided at the previous policy step (the decision at t is not yet made).

        ``final``: the action decided at the last policy step before t, when t lies between steps.
        """
        period = self._policy_period
        steps = context.get_time() / period
        if final:
            if abs(steps - round(steps)) < 1e-9:
                return  # on a step: the periodic event just wrote the previous decision
            decided = int(np.floor(steps)) * period
        else:
            decided = (round(steps) - 1) * period
        if decided >= 0:
            self._publish(topic, context, stamp_shift=decided - context.get_time())

    def _publish_wrench(self, context, final: bool = False):
        """Samples taken in [t − batch·period, t) (all since the last batch when ``final``)."""
        if self.sink is None:
            return
        t = context.get_time()
        window = self._value("ft.window", context).reshape(-1, 6)
        period = self._ft_period
        step_now = round(t / period)  # the window's newest row is the sample of step_now - 1
        batch_steps = self._ft_batch
        first = (step_now // batch_steps) * batch_steps if final else step_now - batch_steps
        steps = [step for step in range(max(first, 0), step_now) if step % self._ft_decimation == 0]
        rows = window[[len(window) - (step_now - step) for step in steps]]
        if not np.isfinite(rows).all():  # the named error of encode_json
            for row in rows:
                encode_json({"force": row[:3].tolist(), "torque": row[3:].tolist()}, "/ft/wrench")
        for step, row in zip(steps, rows.tolist(), strict=True):
            self.sink.write("/ft/wrench", round(step * period * NS), (WRENCH_JSON % tuple(row)).encode())

    @contextlib.contextmanager
    def episode(self, sink, seed: int, root_context):
        """Records one episode into ``sink`` (an ``McapSink``) while the block runs; the block fills the dict
        it is given with the episode's summary (``end_episode``'s fields). Whatever the block raises (a solver
        failure, a bad message, Ctrl-C), the episode is closed in the file first, as ``error``, so nothing
        recorded is lost. ``sink`` None records nothing."""
        summary = {}
        if sink is None:
            yield summary
            return
        self.sink = sink
        sink.describe_bodies(self.body_names)
        sink.begin_episode(seed)
        if self.scene is not None:
            sink.write_scene(self.scene)
        try:
            yield summary
        except BaseException as error:
            self.flush(root_context)
            self.sink = None
            sink.end_episode(
                outcome="error", error=f"{type(error).__name__}: {error}", end_time=root_context.get_time()
            )
            raise
        self.flush(root_context)
        self.sink = None
        sink.end_episode(**summary, end_time=root_context.get_time())

    def flush(self, root_context) -> None:
        """Writes what the periodic events have not yet written; call once when an episode stops.

        That is: the events due exactly at the stop time that Drake had not yet
        dispatched (``events.due_but_not_dispatched``); the F/T samples since the last batch;
        and the last policy action when the episode stopped between steps.
        """
        context = self.GetMyContextFromRoot(root_context)
        t = context.get_time()
        for period, handler in self._events.values():
            if due_but_not_dispatched(t, period):
                handler(context)
        if "/ft/wrench" in self._rates:
            self._publish_wrench(context, final=True)
        for topic in DECISIONS:
            if topic in self._rates:
                self._publish_decision(topic, context, final=True)
