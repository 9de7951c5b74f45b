"""MCAP recording: golden round trip, metadata, recovery, bad files, configuration."""

import dataclasses
import json
import shutil

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.reader import make_reader
from mcap.writer import Writer
from pydrake.systems.analysis import Simulator

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.policies import make_constant_policy
from vt_drake.recording.reader import DamagedLogWarning, LogError, RecoveredLogWarning, open_log
from vt_drake.recording.recorder import WRENCH_JSON, McapSink
from vt_drake.recording.topics import PERTURBATION_TOPICS, SCENE_TOPIC, TOPICS, encode_json
from vt_drake.scenario import dump_scenario, load_scenario_string


def test_topics_schemas_and_counts(recorded):
    log = open_log(recorded[0])
    topics = log.topics()
    # A heuristic policy has no features to record; perturbations that are off record nothing.
    expected = [t for t in TOPICS if not t.optional and t.name not in PERTURBATION_TOPICS]
    assert set(topics) == {t.name for t in expected} | {SCENE_TOPIC}  # and the scene, once an episode
    schemas = {name: schema for name, (schema, _) in topics.items()}
    assert schemas == {t.name: t.schema_name for t in expected} | {SCENE_TOPIC: "foxglove.SceneUpdate"}
    counts = {name: count for name, (_, count) in topics.items()}
    assert counts[SCENE_TOPIC] == 1
    for name in ["/camera/rgb", "/camera/depth", "/camera/label", "/task/reward", "/task/stage", "/tf"]:
        assert counts[name] == 21  # t = 0, 0.05, ..., 1.0
    for name in ["/robot/joint_states", "/robot/ee", "/control/desired", "/control/torque", "/task/contact"]:
        assert counts[name] == 201
    assert counts["/ft/wrench"] == 1000  # every 1 kHz sample, t = 0 ... 0.999 s
    assert counts["/policy/action"] == 20  # decided at t = 0 ... 0.95 s


def test_metadata(recorded, every_topic):
    path, result = recorded
    log = open_log(path)
    assert log.metadata["vt_drake"]["scenario"] == dump_scenario(every_topic)
    assert log.metadata["vt_drake"]["version.drake"] == "1.51.1"
    (episode,) = log.episodes()
    assert episode.seed == 4 and episode.info["outcome"] == result.stage.name.lower()
    assert int(episode.info["steps"]) == result.steps == 20


def test_values_equal_what_the_diagram_produced(recorded, scenario):
    """Re-simulate the same seed without recording and compare at policy steps."""
    path, _ = recorded
    episode = open_log(path).load_episode(0)
    loop = build_closed_loop(scenario, "heuristic")
    simulator = Simulator(loop.diagram)
    context = simulator.get_mutable_context()
    loop.reset(context, 4)
    simulator.Initialize()
    for k in [0, 7, 19]:
        if k:  # AdvanceTo(t > 0) stops before the events of t, where the recorder publishes
            simulator.AdvanceTo(k * 0.05)
        out = {
            name: loop.diagram.GetOutputPort(name).Eval(context)
            for name in ["robot.ee_pose", "robot.ee_velocity", "robot.joint_state", "ft.window", "task.peg_in_hole"]
        }
        # Renders of the same state by two VTK render contexts differ slightly (a few levels
        # of colour, < 0.5 mm of depth): images are compared with tolerances, the rest exactly.
        rgb = loop.diagram.GetOutputPort("camera.rgb").Eval(context).data.astype(int)
        assert np.abs(episode["image"][k].astype(int) - rgb).max() <= 8
        assert np.abs(episode["image"][k].astype(int) - rgb).mean() < 0.5
        depth = loop.diagram.GetOutputPort("camera.depth").Eval(context).data[:, :, 0]
        np.testing.assert_allclose(episode["depth"][k], depth, atol=5e-4)  # depth-buffer precision
        label = loop.diagram.GetOutputPort("camera.label").Eval(context).data[:, :, 0]
        np.testing.assert_array_equal(episode["label"][k], label)
        np.testing.assert_array_equal(
            episode["proprio"][k], np.concatenate([out["robot.ee_pose"], out["robot.ee_velocity"]])
        )
        np.testing.assert_array_equal(episode["joints"][k], out["robot.joint_state"])
        np.testing.assert_array_equal(episode["ft"][k], out["ft.window"].reshape(-1, 6))
        np.testing.assert_array_equal(episode["peg_in_hole"][k], out["task.peg_in_hole"])
        simulator.AdvanceTo(k * 0.05 + 0.001)  # the decision of t_k is now in the state
        np.testing.assert_array_equal(episode["action"][k], loop.diagram.GetOutputPort("policy.action").Eval(context))
        simulator.AdvanceTo((k + 1) * 0.05)
        assert episode["reward"][k] == loop.diagram.GetOutputPort("task.reward").Eval(context)[0]
        assert episode["stage"][k] == loop.diagram.GetOutputPort("task.stage").Eval(context)[0]


def test_truncated_file_recovers_complete_chunks(recorded, tmp_path):
    path = tmp_path / "cut.mcap"
    data = recorded[0].read_bytes()
    path.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.warns(RecoveredLogWarning, match=r"recovered \d+ messages"):
        log = open_log(path)
    recovered, _, size = log.recovered
    total = sum(count for _, count in open_log(recorded[0]).topics().values())
    assert 0 < recovered < total and size == len(path.read_bytes())
    assert all(value is not None for _, _, value in log.messages())  # every recovered message decodes
    assert log.episodes()[0].info["outcome"] == "unknown"  # the episode record was in the lost tail


def test_a_log_cut_before_its_first_complete_chunk_is_one_error(recorded, tmp_path):
    data = recorded[0].read_bytes()
    with open(recorded[0], "rb") as f:
        first = make_reader(f).get_summary().chunk_indexes[0]
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: first.chunk_start_offset + first.chunk_length // 2])  # the metadata, half a chunk
    with pytest.raises(LogError, match="cut before its first complete chunk"):
        open_log(path)


def test_a_flipped_byte_inside_a_chunk_is_reported_and_its_messages_never_returned(recorded, tmp_path):
    data = bytearray(recorded[0].read_bytes())
    with open(recorded[0], "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 3
    middle = chunks[1]
    data[middle.chunk_start_offset + middle.chunk_length // 2] ^= 0x01  # one bit, inside the compressed records
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(data))
    with pytest.warns(DamagedLogWarning, match=r"chunk 1 \(t=[0-9.]+-[0-9.]+ s\) is damaged"):
        log = open_log(path)
    assert [number for number, _, _ in log.damaged] == [1]
    original = {(t, topic): data for topic, _, t, data in open_log(recorded[0]).raw_messages()}
    read = {(t, topic): data for topic, _, t, data in log.raw_messages()}
    assert read.items() <= original.items()  # nothing returned differs from what was written
    lost = original.keys() - read.keys()
    assert lost and all(middle.message_start_time <= t <= middle.message_end_time for t, _ in lost)


def test_bad_files_are_named(tmp_path, recorded):
    text = tmp_path / "notes.mcap"
    text.write_text("not a log")
    with pytest.raises(LogError, match=r"notes\.mcap: not an MCAP file"):
        open_log(text)
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        writer = Writer(f)
        writer.start()
        writer.finish()
    with pytest.raises(LogError, match=r"foreign\.mcap: an MCAP file, but not a vt_drake log"):
        open_log(foreign)
    with pytest.raises(LogError, match="no such file"):
        open_log(tmp_path / "missing.mcap")
    corrupt = tmp_path / "corrupt.mcap"
    data = bytearray(recorded[0].read_bytes())
    with open(recorded[0], "rb") as f:
        chunk = make_reader(f).get_summary().chunk_indexes[1]
    start = chunk.chunk_start_offset + chunk.chunk_length // 2  # zero a stretch at the middle of a compressed chunk
    data[start : start + 4096] = bytes(4096)
    corrupt.write_bytes(bytes(data))
    with pytest.warns(DamagedLogWarning, match=r"corrupt\.mcap: chunk 1 .* is damaged \(ZstdError"):
        log = open_log(corrupt)
    assert all(value is not None for _, _, value in log.messages())  # the other chunks still read


def test_overwrite_replaces_a_log_only_with_a_complete_one(scenario, tmp_path):
    path = tmp_path / "run.mcap"
    with McapSink(path, scenario) as sink:
        sink.begin_episode(1)
        sink.end_episode(outcome="completed")
    good = path.read_bytes()
    with McapSink(path, scenario, overwrite=True) as sink:  # a run that fails: the old log stays
        sink.begin_episode(2)
        assert path.read_bytes() == good  # written beside, not over it
        sink.end_episode(outcome="error", error="RuntimeError: solver failed")
    assert path.read_bytes() == good
    failed = tmp_path / "run.failed.mcap"
    assert open_log(failed).episodes()[0].info["error"] == "RuntimeError: solver failed"  # kept, not lost
    with McapSink(path, scenario, overwrite=True) as sink:
        sink.begin_episode(3)
        sink.end_episode(outcome="completed")
    assert open_log(path).episodes()[0].seed == 3 and sorted(p.name for p in tmp_path.iterdir()) == [
        "run.failed.mcap",
        "run.mcap",
    ]


def test_never_overwrites_unless_asked(recorded, scenario, tmp_path):
    path = tmp_path / "kept.mcap"
    shutil.copy(recorded[0], path)
    with pytest.raises(FileExistsError, match=r"kept\.mcap: exists"):
        McapSink(path, scenario)
    McapSink(path, scenario, overwrite=True).close()


def test_error_in_the_simulation_still_finalises_the_file(scenario, tmp_path):
    path = tmp_path / "nan.mcap"
    loop = build_closed_loop(scenario, make_constant_policy([np.nan, 0.0, 0.0]), record=True)
    with pytest.raises(ValueError, match="policy.action"), McapSink(path, scenario) as sink:
        run_episode(loop, seed=0, duration=1.0, sink=sink)
    assert not path.exists()  # a failed run is never at the path asked for: it is kept beside it
    log = open_log(tmp_path / "nan.failed.mcap")  # a finished file: no recovery needed
    assert log.recovered is None
    (episode,) = log.episodes()
    assert episode.info["outcome"] == "error" and "non-finite" in episode.info["error"]
    assert log.topics()["/robot/ee"][1] > 0


def test_topics_switch_off_and_change_rate(scenario, tmp_path):
    tuned = dataclasses.replace(
        scenario,
        recording=load_scenario_string(
            "recording:\n  topics:\n    /camera/rgb: {enabled: false}\n    /camera/label: {}\n"
            "    /robot/ee: {rate: 100}\n    /ft/wrench: {rate: 100}\n"
        ).recording,
    )
    path = tmp_path / "tuned.mcap"
    loop = build_closed_loop(tuned, "heuristic", record=True)
    with McapSink(path, tuned) as sink:
        run_episode(loop, seed=0, duration=0.5, stop_on_completion=False, sink=sink)
    topics = open_log(path).topics()
    assert "/camera/rgb" not in topics and "/camera/depth" not in topics  # off; off by default
    assert topics["/camera/label"][1] == 11  # on when named
    assert topics["/robot/ee"][1] == 51 and topics["/robot/joint_states"][1] == 101
    assert topics["/ft/wrench"][1] == 50  # every 10th sample, t = 0, 0.01, ..., 0.49
    times = [t for _, t, _ in open_log(path).messages("/ft/wrench")]
    assert times == [10_000_000 * i for i in range(50)]
    unknown = dataclasses.replace(
        scenario,
        recording=load_scenario_string("recording:\n  topics:\n    /camera/rgbd: {enabled: false}\n").recording,
    )
    with pytest.raises(ValueError, match="recording.topics: unknown topic '/camera/rgbd'"):
        build_closed_loop(unknown, "heuristic", record=True)


def test_several_episodes_in_one_file(scenario, tmp_path):
    path = tmp_path / "two.mcap"
    loop = build_closed_loop(scenario, "random", record=True)
    with McapSink(path, scenario) as sink:
        run_episode(loop, seed=1, duration=0.3, sink=sink)
        run_episode(loop, seed=2, duration=0.2, sink=sink)
    log = open_log(path)
    first, second = log.episodes()
    assert (first.seed, second.seed) == (1, 2) and second.start_ns > first.end_ns
    assert len(log.load_episode(0)["action"]) == 6 and len(log.load_episode(1)["action"]) == 4
    with pytest.raises(LogError, match="no episode 2"):
        log.load_episode(2)
    # The stamps inside the Foxglove messages are their log times, in the second episode too.
    images = [(t, RawImage.FromString(data)) for _, _, t, data in log.raw_messages("/camera/rgb")]
    transforms = [(t, FrameTransforms.FromString(data)) for _, _, t, data in log.raw_messages("/tf")]
    assert images[-1][0] >= second.start_ns
    for t, message in images:
        assert message.timestamp.seconds * 10**9 + message.timestamp.nanos == t
    for t, message in transforms:
        assert {tf.timestamp.seconds * 10**9 + tf.timestamp.nanos for tf in message.transforms} == {t}


def test_non_finite_json_values_are_errors_naming_topic_and_field():
    assert encode_json({"torque": [1.0, 2.0], "saturation": 0.0}, "/control/torque") == (
        b'{"torque":[1.0,2.0],"saturation":0.0}'
    )
    with pytest.raises(ValueError, match=r"/control/torque: field 'torque' is not finite"):
        encode_json({"torque": [1.0, float("nan")], "saturation": 0.0}, "/control/torque")
    with pytest.raises(ValueError, match=r"/task/reward: field 'reward' is not finite"):
        encode_json({"reward": float("inf")}, "/task/reward")


def test_the_recorded_scenario_states_the_duration_that_ran(tmp_path):
    from sims.simulate import main

    path = tmp_path / "short.mcap"
    main(["--scenario", "square", "--policy", "random", "--duration", "0.2", "--full", "--record", str(path)])
    recorded = load_scenario_string(open_log(path).metadata["vt_drake"]["scenario"])
    assert recorded.duration == 0.2


def test_ctrl_c_still_finalises_the_file(scenario, tmp_path):
    """KeyboardInterrupt raised inside the simulation (as Ctrl-C is) closes the episode and the file."""
    from vt_drake.policies.base import PolicySystem

    class Interrupted(PolicySystem):
        def act(self, context, state):
            if context.get_time() >= 0.2:
                raise KeyboardInterrupt
            return np.zeros(3)

    path = tmp_path / "interrupted.mcap"
    loop = build_closed_loop(scenario, Interrupted(0.05), record=True)
    with pytest.raises(KeyboardInterrupt), McapSink(path, scenario) as sink:
        run_episode(loop, seed=0, duration=1.0, sink=sink)
    log = open_log(path)
    assert log.recovered is None and log.episodes()[0].info["error"].startswith("KeyboardInterrupt")
    assert log.topics()["/ft/wrench"][1] == 200  # every sample up to the interruption at 0.2 s


@pytest.mark.parametrize("topic", ["/policy/action", "/policy/features"])
def test_decisions_are_recorded_once_per_policy_step(scenario, topic):
    from vt_drake.recording.recorder import topic_rates

    tuned = dataclasses.replace(
        scenario, recording=load_scenario_string(f"recording:\n  topics:\n    {topic}: {{rate: 10}}\n").recording
    )
    with pytest.raises(ValueError, match=topic):
        topic_rates(tuned)


def test_wrench_samples_are_written_as_json_writes_them():
    rows = np.random.default_rng(0).normal(scale=50.0, size=(100, 6))
    rows[0] = [-0.0, 0.0, 1e-300, -1e300, 5e-324, 123456789.125]
    for row in rows.tolist():
        payload = {"force": row[:3], "torque": row[3:]}
        assert (WRENCH_JSON % tuple(row)).encode() == encode_json(payload, "/ft/wrench")
        assert json.loads(WRENCH_JSON % tuple(row)) == payload
