"""Reading vt_drake MCAP logs: episodes, time ranges, and arrays aligned on policy steps.

``open_log(path)`` validates the file and returns an ``McapLog``. A file cut
off mid-write (a killed process) is read through the recovery path: every
complete chunk is kept and a ``RecoveredLogWarning`` says how much. A file
that is not MCAP, not a vt_drake log, or corrupt raises ``LogError`` naming
the file and what is wrong.
"""

import collections
import dataclasses
import json
import warnings
import zlib
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from vt_drake.scenario import Scenario, load_scenario_string

MAGIC = b"\x89MCAP0\r\n"
# MCAP's record layout (opcode, 8-byte length, fields): the footer's and DataEnd's sizes and opcodes.
FOOTER_OPCODE, FOOTER_RECORD = 0x02, 1 + 8 + 8 + 8 + 4
DATA_END_OPCODE, DATA_END_RECORD = 0x0F, 1 + 8 + 4
NS = 1_000_000_000


class LogError(RuntimeError):
    """A log that cannot be read; the message names the file and the problem."""


class RecoveredLogWarning(UserWarning):
    """A truncated log was read up to its last complete chunk."""


class DamagedLogWarning(UserWarning):
    """A chunk of a log failed its CRC (or does not decode): its messages are left out, never returned."""


@dataclasses.dataclass(frozen=True)
class Episode:
    index: int
    seed: int
    start_ns: int
    end_ns: int
    info: dict  # the episode's metadata record (outcome, steps, ...)


_IMAGE_DTYPES = {"rgb8": (np.uint8, 3), "32FC1": (np.float32, None), "16UC1": (np.int16, None)}


def decode(schema_name: str, data: bytes):
    """A message as Python values: images as numpy arrays, transforms as dicts, the scene as its primitives
    per body, JSON as dicts."""
    if schema_name == "foxglove.RawImage":
        image = RawImage.FromString(data)
        dtype, channels = _IMAGE_DTYPES[image.encoding]
        shape = (image.height, image.width) + ((channels,) if channels else ())
        return np.frombuffer(image.data, dtype=dtype).reshape(shape)
    if schema_name == "foxglove.FrameTransforms":
        message = FrameTransforms.FromString(data)
        return {
            t.child_frame_id: [t.translation.x, t.translation.y, t.translation.z]
            + [t.rotation.w, t.rotation.x, t.rotation.y, t.rotation.z]
            for t in message.transforms
        }
    if schema_name == "foxglove.SceneUpdate":  # per body: its primitives' kinds and counts
        message = SceneUpdate.FromString(data)
        kinds = ("cylinders", "spheres", "cubes", "triangles")
        return {e.frame_id: {k: len(getattr(e, k)) for k in kinds if len(getattr(e, k))} for e in message.entities}
    return json.loads(data)


class McapLog:
    """One log file. Use ``open_log``."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.recovered = None  # (messages, bytes read, file size) when read through recovery
        self.damaged = []  # (chunk number, first and last message time ns) of each chunk that failed its CRC
        self._messages = None  # in-memory (topic, schema, log_time, data) after recovery
        try:
            with open(self.path, "rb") as f:
                if f.read(len(MAGIC)) != MAGIC:
                    raise LogError(f"{self.path}: not an MCAP file (the first bytes are not the MCAP magic)")
        except FileNotFoundError:
            raise LogError(f"{self.path}: no such file") from None
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f)
                self._summary = reader.get_summary()
                self.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            if self._summary is None:
                raise McapError("no summary section")
        except Exception as e:  # a missing or damaged summary: read what the chunks hold
            self._recover(e)
        else:
            self._leave_out_damaged_chunks()
        if "vt_drake" not in self.metadata:
            raise LogError(f"{self.path}: an MCAP file, but not a vt_drake log (no 'vt_drake' metadata record)")

    def _leave_out_damaged_chunks(self) -> None:
        """Checks every chunk against its CRC; a chunk that fails (or does not decompress) is named in a
        ``DamagedLogWarning`` with its time range and left out of the summary that reads the messages."""
        good, damaged = [], []
        with open(self.path, "rb") as f:
            for number, index in enumerate(self._summary.chunk_indexes):
                try:
                    f.seek(index.chunk_start_offset + 1 + 8)  # past the record's opcode and length
                    for _ in breakup_chunk(Chunk.read(ReadDataStream(f)), validate_crc=True):
                        pass
                except Exception as e:  # a CRC mismatch, a bad compression frame, a cut record
                    damaged.append((number, index, e))
                else:
                    good.append(index)
        for number, index, error in damaged:
            warnings.warn(
                f"{self.path}: chunk {number} (t={index.message_start_time / NS:.3f}-{index.message_end_time / NS:.3f}"
                f" s) is damaged ({type(error).__name__}: {error}); its messages are left out",
                DamagedLogWarning,
                stacklevel=4,
            )
        self._summary.chunk_indexes[:] = good
        self.damaged = [(number, index.message_start_time, index.message_end_time) for number, index, _ in damaged]
        if not damaged and not self._data_section_intact():
            raise LogError(
                f"{self.path}: damaged outside its chunks (every chunk's CRC holds, the data section's does not: "
                "its metadata, schemas or channels changed); not read"
            )

    def _data_section_intact(self) -> bool:
        """The data section's CRC (MCAP's DataEnd record: the magic and every record before it, metadata,
        schemas and channels included) against the bytes; True where the file records none."""
        data = self.path.read_bytes()
        footer = len(data) - len(MAGIC) - FOOTER_RECORD
        if footer < 0 or data[footer] != FOOTER_OPCODE:
            return True
        summary_start = int.from_bytes(data[footer + 9 : footer + 17], "little")
        end = summary_start - DATA_END_RECORD if summary_start else footer - DATA_END_RECORD
        if end < 0 or data[end] != DATA_END_OPCODE:
            return True
        recorded = int.from_bytes(data[end + 9 : end + 13], "little")
        return recorded == 0 or zlib.crc32(data[:end]) == recorded

    def _recover(self, cause: Exception) -> None:
        size = self.path.stat().st_size
        schemas, channels, messages, metadata = {}, {}, [], {}
        offset = 0
        with open(self.path, "rb") as f:
            stream = StreamReader(f, emit_chunks=True)
            try:
                for record in stream.records:
                    offset = f.tell()
                    inner = breakup_chunk(record, validate_crc=True) if isinstance(record, Chunk) else [record]
                    for r in inner:
                        if isinstance(r, Schema):
                            schemas[r.id] = r.name
                        elif isinstance(r, Channel):
                            channels[r.id] = (r.topic, r.schema_id)
                        elif isinstance(r, Message):
                            topic, schema_id = channels[r.channel_id]
                            messages.append((topic, schemas.get(schema_id, ""), r.log_time, r.data))
                        elif isinstance(r, Metadata):
                            metadata[r.name] = dict(r.metadata)
            except Exception as e:  # the truncated or damaged tail ends the recovery
                stop = e
            else:
                stop = None
        if not messages and not metadata:
            raise LogError(f"{self.path}: unreadable MCAP ({cause}); nothing could be recovered") from None
        if not messages:
            raise LogError(
                f"{self.path}: incomplete MCAP ({cause}), cut before its first complete chunk: no message to read"
            ) from None
        messages.sort(key=lambda m: m[2])
        self._messages, self.metadata, self._summary = messages, metadata, None
        self.recovered = (len(messages), offset, size)
        reached = f", up to t={messages[-1][2] / NS:.3f} s" if messages else ""
        reason = f" ({type(stop).__name__}: {stop})" if stop else ""
        warnings.warn(
            f"{self.path}: incomplete MCAP ({cause}); read {offset} of {size} bytes{reason}; "
            f"recovered {len(messages)} messages from the complete chunks{reached}",
            RecoveredLogWarning,
            stacklevel=3,
        )

    # --- what the file holds -------------------------------------------------------------
    @property
    def scenario(self) -> Scenario:
        return load_scenario_string(self.metadata["vt_drake"]["scenario"])

    def topics(self) -> dict[str, tuple[str, int]]:
        """Topic -> (schema name, message count)."""
        if self._summary is None:
            counts = collections.Counter((topic, schema) for topic, schema, _, _ in self._messages)
            return {topic: (schema, n) for (topic, schema), n in counts.items()}
        s = self._summary
        return {
            ch.topic: (
                s.schemas[ch.schema_id].name if ch.schema_id in s.schemas else "",
                s.statistics.channel_message_counts.get(cid, 0),
            )
            for cid, ch in s.channels.items()
        }

    def time_range(self) -> tuple[int, int]:
        if self._summary is None:
            return self._messages[0][2], self._messages[-1][2]
        return self._summary.statistics.message_start_time, self._summary.statistics.message_end_time

    def episodes(self) -> list[Episode]:
        found = []
        for name, record in self.metadata.items():
            if name.startswith("episode."):
                found.append(
                    Episode(
                        int(record["index"]),
                        int(record["seed"]),
                        int(record["start_ns"]),
                        int(record["end_ns"]),
                        record,
                    )
                )
        if not found:  # recovered before any episode was closed: one episode over everything
            start, end = self.time_range()
            found.append(Episode(0, int(self.metadata["vt_drake"].get("seed", 0)), start, end, {"outcome": "unknown"}))
        return sorted(found, key=lambda e: e.index)

    # --- messages ----------------------------------------------------------------------------
    def raw_messages(self, topics=None, start_ns=None, end_ns=None):
        """(topic, schema name, log_time ns, bytes) in time order, reading only the chunks in range."""
        topics = [topics] if isinstance(topics, str) else topics
        if self._summary is None:
            for message in self._messages:
                if (
                    (topics is None or message[0] in topics)
                    and (start_ns is None or message[2] >= start_ns)
                    and (end_ns is None or message[2] <= end_ns)
                ):
                    yield message
            return
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f)
                reader._summary = self._summary  # noqa: SLF001 (mcap's cached summary: the damaged chunks left out)
                messages = reader.iter_messages(topics, starting_at=start_ns, ending_at=end_ns)
                for schema, channel, message in messages:
                    yield channel.topic, schema.name if schema else "", message.log_time, message.data
        except Exception as e:  # mcap, zstd and protobuf errors alike: name the file
            raise LogError(f"{self.path}: corrupt MCAP data ({type(e).__name__}: {e})") from None

    def messages(self, topics=None, start_ns=None, end_ns=None):
        """(topic, log_time ns, decoded value) in time order."""
        for topic, schema, time_ns, data in self.raw_messages(topics, start_ns, end_ns):
            try:
                yield topic, time_ns, decode(schema, data)
            except Exception as e:
                raise LogError(
                    f"{self.path}: message on {topic} at t={time_ns / NS:.6f} s does not decode ({e})"
                ) from None

    # --- training view -----------------------------------------------------------------------
    def load_episode(self, index: int = 0) -> dict[str, np.ndarray]:
        """One episode as arrays aligned on its policy steps k = 0..N-1 (t_k = k · policy period).

        image (N,H,W,3) uint8, depth (N,H,W) float32 m, label (N,H,W) int16 body ids:
        the camera at t_k. ft (N,W,6): the F/T window the policy saw at t_k (samples
        t_k − W·period ... t_k − period). proprio (N,13): p_WE, quaternion R_WE, v_WE, ω_WE at
        t_k. joints (N,14). action (N,3): decided at t_k (features (N,z): what a learned policy
        encoded then, when recorded). reward (N,), stage (N,): after the
        action, at t_k+1. ft_next (N,S,6): the F/T samples during the step, [t_k, t_k+1).
        contact_next (N,) bool: the peg touched anything in (t_k, t_k+1] (ground truth, 200 Hz).
        peg_in_hole (N,7): p_HE, quaternion R_HE at t_k (ground truth, the hole frame).
        body_poses (N,B,7) with body_names (B,) and body_ids (B,) (their render label ids):
        /tf at t_k. time (N,) s.
        """
        episodes = {e.index: e for e in self.episodes()}
        if index not in episodes:
            raise LogError(f"{self.path}: no episode {index}; episodes are {sorted(episodes)}")
        episode = episodes[index]
        scenario = self.scenario
        period_ns = round(scenario.control.policy_period * NS)
        ft_period_ns = round(scenario.ft.period * NS)
        window = scenario.ft.window
        by_topic = {}
        wanted_200hz = {"/robot/ee", "/robot/joint_states"}
        contact = []  # (relative time, contact) of every /task/contact sample
        for topic, schema, time_ns, data in self.raw_messages(start_ns=episode.start_ns, end_ns=episode.end_ns):
            rel = time_ns - episode.start_ns
            if topic == "/task/contact":
                contact.append((rel, decode(schema, data)["contact"]))
                continue
            if topic in wanted_200hz and rel % period_ns:
                continue  # only the policy steps are needed
            if topic in {"/control/desired", "/control/torque"}:
                continue
            by_topic.setdefault(topic, {})[rel] = (schema, data)
        actions = by_topic.get("/policy/action", {})
        rewards = by_topic.get("/task/reward", {})
        steps = [t for t in sorted(actions) if t + period_ns in rewards]
        if not steps:
            raise LogError(f"{self.path}: episode {index} has no complete policy step")

        def at(topic, t):
            try:
                schema, data = by_topic[topic][t]
            except KeyError:
                raise LogError(f"{self.path}: episode {index}: no {topic} message at t={t / NS:.3f} s") from None
            return decode(schema, data)

        ft_samples = by_topic.get("/ft/wrench", {})
        zero = {"force": [0.0] * 3, "torque": [0.0] * 3}

        def ft_rows(times):
            rows = []
            for s in times:
                sample = decode("", ft_samples[s][1]) if s in ft_samples else zero  # before t=0: zeros
                rows.append(sample["force"] + sample["torque"])
            return rows

        def ft_window(t):
            return ft_rows(t - j * ft_period_ns for j in range(window, 0, -1))

        per_step = period_ns // ft_period_ns

        out = {"time": np.array(steps, dtype=float) / NS}
        if "/camera/rgb" in by_topic:
            out["image"] = np.stack([at("/camera/rgb", t) for t in steps])
        if "/camera/depth" in by_topic:
            out["depth"] = np.stack([at("/camera/depth", t) for t in steps])
        if "/camera/label" in by_topic:
            out["label"] = np.stack([at("/camera/label", t) for t in steps])
        if ft_samples:
            out["ft"] = np.array([ft_window(t) for t in steps])
            out["ft_next"] = np.array([ft_rows(t + j * ft_period_ns for j in range(per_step)) for t in steps])
        if contact:
            times, values = np.array([c[0] for c in contact]), np.array([c[1] for c in contact])
            out["contact_next"] = np.array([values[(times > t) & (times <= t + period_ns)].any() for t in steps])
        if "/robot/ee" in by_topic:
            ee = [at("/robot/ee", t) for t in steps]
            out["proprio"] = np.array(
                [e["position"] + e["orientation"] + e["linear_velocity"] + e["angular_velocity"] for e in ee]
            )
        if "/robot/joint_states" in by_topic:
            joints = [at("/robot/joint_states", t) for t in steps]
            out["joints"] = np.array([j["position"] + j["velocity"] for j in joints])
        out["action"] = np.array([at("/policy/action", t)["delta"] for t in steps])
        if "/policy/features" in by_topic:
            out["features"] = np.array([at("/policy/features", t)["z"] for t in steps])
        out["reward"] = np.array([at("/task/reward", t + period_ns)["reward"] for t in steps])
        if "/task/stage" in by_topic:
            out["stage"] = np.array([at("/task/stage", t + period_ns)["stage"] for t in steps], dtype=np.int64)
        if "/task/peg_in_hole" in by_topic:
            poses = [at("/task/peg_in_hole", t) for t in steps]
            out["peg_in_hole"] = np.array([p["position"] + p["orientation"] for p in poses])
        if "/tf" in by_topic:
            frames = [at("/tf", t) for t in steps]
            names = sorted(frames[0])
            out["body_names"] = np.array(names)
            ids = self.metadata.get("bodies", {})
            out["body_ids"] = np.array([int(ids.get(n, -1)) for n in names])
            out["body_poses"] = np.array([[f[n] for n in names] for f in frames])
        return out


def open_log(path) -> McapLog:
    """Opens and validates a vt_drake log (see the module docstring)."""
    return McapLog(Path(path))
