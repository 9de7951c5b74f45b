"""The hardware station and the simulated driver, connected by nothing but LCM messages (vt_drake/hardware.py).

Each test runs the two sides in lockstep on two in-process buses (``memq://``) joined by wires; a fault is
what a wire does to a message (drop it, delay it, replace it)."""

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
from drake import lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.common.value import AbstractValue
from pydrake.systems.sensors import ImageRgb8U

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.hardware import Bridge, build_arm_side
from vt_drake.policies import make_constant_policy
from vt_drake.policies.base import PolicySystem
from vt_drake.scenario import load_scenario, validate
from vt_drake.systems.lcm_message import MessageError

SEED = 6_000_000  # a report seed (rl.evaluation.PROTOCOLS): the same box and start in both loops


def calibrated(scenario):
    """A scenario whose cell has calibrated the hole (each bridge episode sets it to the sampled box's)."""
    return dataclasses.replace(
        scenario, hardware=dataclasses.replace(scenario.hardware, hole_position=[0.6, 0.0, 0.05])
    )


@pytest.fixture(scope="module")
def scenario():
    return calibrated(load_scenario("square"))


@pytest.fixture(scope="module")
def heuristic_bridge(scenario):
    return Bridge(scenario, "heuristic")


def test_heuristic_completes_through_lcm_as_in_the_direct_loop(scenario, heuristic_bridge):
    direct = run_episode(build_closed_loop(scenario, "heuristic"), SEED, scenario.duration, settle=2.0)
    bridged = heuristic_bridge.run_episode(SEED, scenario.duration, settle=2.0, calibrate=True)
    assert direct.outcome == "completed" and bridged.outcome == "completed"
    assert bridged.arm_stop is None and bridged.driver_stop is None and bridged.stale_steps == 0
    # A command reaches the driver one status period after its status: the same insertion, within 20 ms and 5 N
    # (measured: 5 ms, 2.2 N).
    assert abs(bridged.completion_time - direct.completion_time) < 0.02
    assert abs(bridged.peak_contact_force - direct.peak_contact_force) < 5.0


def test_status_lost_stops_the_arm_and_its_last_command_expires(heuristic_bridge, scenario):
    hardware = scenario.hardware

    def drop_status_after_half_a_second(channel, data, time):
        return None if channel == hardware.status_channel and time > 0.5 else data

    heuristic_bridge.to_arm.fault = drop_status_after_half_a_second
    try:
        result = heuristic_bridge.run_episode(SEED, 2.0, calibrate=True)
    finally:
        heuristic_bridge.to_arm.fault = None
    assert result.outcome == "stopped" and result.arm_stop.startswith("driver status lost")
    # The arm side stops within its timeout of the last status, and commands nothing after.
    assert (
        0.5 + hardware.status_timeout <= result.final_time <= 0.5 + hardware.status_timeout + 3 * hardware.status_period
    )
    assert result.expired  # the driver honoured the 50 ms expiry of the last command


def _status_fault(channel_name, corrupt):
    """A fault that replaces every status after 0.3 s with ``corrupt(status)``."""

    def fault(channel, data, time):
        if channel != channel_name or time <= 0.3:
            return data
        status = lcmt_iiwa_status.decode(data)
        corrupt(status)
        return status.encode()

    return fault


STATUS_ARRAYS = (
    "joint_position_measured",
    "joint_velocity_estimated",
    "joint_position_commanded",
    "joint_position_ipo",
    "joint_torque_measured",
    "joint_torque_commanded",
    "joint_torque_external",
)


def nan_position(status):
    status.joint_position_measured = [
        *status.joint_position_measured[:3],
        float("nan"),
        *status.joint_position_measured[4:],
    ]


def six_joints(status):
    status.num_joints = 6
    for field in STATUS_ARRAYS:
        setattr(status, field, list(getattr(status, field))[:6])


@pytest.mark.parametrize(
    "corrupt, message",
    [(nan_position, "joint_position_measured is not finite"), (six_joints, "num_joints 6")],
    ids=["nan", "six-joints"],
)
def test_a_bad_status_is_a_named_error_and_nothing_answers_it(heuristic_bridge, scenario, corrupt, message):
    hardware = scenario.hardware
    fault = _status_fault(hardware.status_channel, corrupt)
    answered = []
    heuristic_bridge.driver_lcm.Subscribe(
        hardware.command_channel, lambda data: answered.append(lcmt_iiwa_command.decode(data).utime * 1e-6)
    )
    heuristic_bridge.to_arm.fault = fault
    try:
        with pytest.raises(MessageError, match=f"{hardware.status_channel}: .*{message}"):
            heuristic_bridge.run_episode(SEED, 1.0, calibrate=True)
    finally:
        heuristic_bridge.to_arm.fault = None
    assert answered and max(answered) <= 0.3 + 1e-9  # every command sent answers a good status


def test_a_late_ft_sensor_holds_the_policy_and_is_recorded(heuristic_bridge, scenario):
    ft_channel = scenario.hardware.ft_channel

    def drop_ft(channel, data, time):
        return None if channel == ft_channel and 0.4 < time < 0.7 else data

    heuristic_bridge.to_arm.fault = drop_ft
    try:
        result = heuristic_bridge.run_episode(SEED, 1.0, calibrate=True)
    finally:
        heuristic_bridge.to_arm.fault = None
    # F/T late (over 5 ms old) from 0.405 s to 0.7 s: the policy steps at 0.45 ... 0.70 s are held.
    assert result.stale_steps == 6
    assert result.arm_stop is None and result.driver_stop is None


class CameraReader(PolicySystem):
    """Holds still, reading the camera: a policy with vision, so that a late image holds it."""

    def __init__(self, scenario):
        super().__init__(scenario.control.policy_period)
        camera = scenario.camera
        self.DeclareAbstractInputPort("camera.rgb", AbstractValue.Make(ImageRgb8U(camera.width, camera.height)))

    def act(self, context, state):
        return np.zeros(3)


def test_a_late_camera_holds_a_policy_with_vision_and_is_recorded(scenario):
    camera_channel = scenario.hardware.camera_channel

    def drop_images(channel, data, time):
        return None if channel == camera_channel and 0.3 < time < 0.6 else data

    bridge = Bridge(scenario, CameraReader(scenario))
    bridge.to_arm.fault = drop_images
    result = bridge.run_episode(SEED, 1.0)
    # The last image before the gap is stamped 0.3 s and the next 0.65 s (20 Hz); over 150 ms old from 0.45 s:
    # the policy steps at 0.5, 0.55, 0.6 and 0.65 s (the image of 0.65 s arrives after that step) are held.
    assert result.stale_steps == 4
    assert Bridge(scenario, CameraReader(scenario)).run_episode(SEED, 1.0).stale_steps == 0


def test_the_drivers_unsafe_state_ends_the_episode_stopped(scenario):
    press = make_constant_policy([0.0, 0.0, -0.01])  # 1 cm a step down, into the box top
    result = Bridge(scenario, press).run_episode(SEED, 6.0)
    direct = run_episode(build_closed_loop(scenario, make_constant_policy([0.0, 0.0, -0.01])), SEED, 6.0)
    assert direct.outcome == "stopped"
    assert result.outcome == "stopped" and result.driver_stop is not None
    assert result.driver_stop.split(":")[0] == direct.stop.split(":")[0]  # the same joint's limit

    # The simulated driver publishes the status that trips it, then nothing: the arm side stops on that status's
    # torque, on the same joint, one status period later (a real driver throws before publishing it: the arm side
    # then stops on the lost status, test_status_lost_stops_the_arm_and_its_last_command_expires).
    def joint_and_time(stop):
        return stop.split(":")[0], float(stop.split(" at ")[1].removesuffix(" s"))

    (joint, driver_time), (arm_joint, arm_time) = joint_and_time(result.driver_stop), joint_and_time(result.arm_stop)
    assert arm_joint == joint and 0 < arm_time - driver_time <= 2 * scenario.hardware.status_period + 1e-9


def test_a_policy_that_reads_the_plants_truth_is_refused_by_name():
    from pydrake.lcm import DrakeLcm

    with pytest.raises(ValueError, match="'task.peg_in_hole'.*hardware.hole_position"):
        build_arm_side(load_scenario("square"), "heuristic", DrakeLcm("memq://"))


def test_hardware_settings_are_checked():
    scenario = load_scenario("square")
    for change, key in (
        ({"control_mode": "position_and_torque"}, "hardware.control_mode"),
        ({"status_timeout": 0.0}, "hardware.status_timeout"),
        ({"ft_channel": "IIWA_STATUS"}, "hardware: the four channels"),
        ({"hole_position": [0.6, 0.0]}, "hardware.hole_position"),
    ):
        with pytest.raises(ValueError, match=key):
            validate(dataclasses.replace(scenario, hardware=dataclasses.replace(scenario.hardware, **change)))


def test_a_seed_is_one_episode_in_both_loops_whatever_the_policy(scenario):
    """A learned policy's noise source takes a number from the seed's generator before the box and the arm's
    start are drawn (``ClosedLoop.reset``), so its episode of a seed is not the heuristic's; the bridge's
    arm side takes it too, so both loops start the same plant for every policy (until 2026-12-25 the bridge
    started a learned policy on the heuristic's episode, and compared it with another one)."""
    starts = {}
    for policy in ("heuristic", "learned"):
        loop, bridge = build_closed_loop(scenario, policy), Bridge(scenario, policy)
        context = loop.simulator.get_mutable_context()
        loop.reset(context, SEED)
        bridge._start(SEED, calibrate=False)
        plant, driver_plant = loop.station.plant, bridge.driver.plant
        starts[policy] = plant.GetPositions(plant.GetMyContextFromRoot(context))
        bridged = driver_plant.GetPositions(driver_plant.GetMyContextFromRoot(bridge.driver_simulator.get_context()))
        np.testing.assert_array_equal(bridged, starts[policy])
    assert np.abs(starts["learned"] - starts["heuristic"]).max() > 1e-3  # two episodes: the draw matters


@pytest.mark.slow
def test_the_shipped_policy_completes_through_lcm_as_in_the_direct_loop(scenario):
    direct = run_episode(build_closed_loop(scenario, "learned"), SEED, scenario.duration, settle=2.0)
    bridged = Bridge(scenario, "learned").run_episode(SEED, scenario.duration, settle=2.0)
    assert direct.outcome == "completed" and bridged.outcome == "completed"
    assert bridged.stale_steps == 0
    assert abs(bridged.completion_time - direct.completion_time) < 0.25
    assert abs(bridged.peak_contact_force - direct.peak_contact_force) < 15.0  # measured 10.4 N (63 vs 53 N)
    assert np.isfinite(bridged.peak_external_torque).all()


def test_a_hardware_episode_records_the_stations_topics_without_the_simulators_truth(scenario, tmp_path):
    from mcap.reader import make_reader

    from vt_drake.recording.recorder import McapSink

    bridge = Bridge(scenario, "heuristic", record=True)
    path = tmp_path / "hardware.mcap"
    with McapSink(path, scenario) as sink:
        result = bridge.run_episode(SEED, 1.0, calibrate=True, sink=sink)
    with open(path, "rb") as stream:  # the mcap library's own reader, not ours
        reader = make_reader(stream)
        counts = {}
        for _, channel, _ in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
        episode = reader.get_summary() and {m.name: m.metadata for m in reader.iter_metadata()}["episode.0"]
    assert not {"/task/reward", "/task/stage", "/task/contact", "/tf"} & set(counts)
    # 1 s: images and the calibrated hole at 20 Hz from t = 0 to the end (1.0 s, flushed), 20 decisions,
    # joint states, the tip and the torque at 200 Hz, every 1 kHz F/T sample (the direct loop's rates).
    assert counts["/camera/rgb"] == counts["/task/peg_in_hole"] == 21 and counts["/policy/action"] == 20
    assert counts["/robot/joint_states"] == counts["/robot/ee"] == counts["/control/torque"] == 201
    assert counts["/ft/wrench"] == 1000
    assert episode["outcome"] == "ended" and episode["stale_steps"] == "0" and result.outcome != "stopped"


def _loopback_multicast(url: str) -> bool:
    from pydrake.lcm import DrakeLcm

    bus, got = DrakeLcm(url), []
    bus.Subscribe("PROBE", got.append)
    bus.Publish("PROBE", b"x")
    bus.HandleSubscriptions(500)
    return bool(got)


def test_vt_sim_driver_and_vt_robot_dry_run_talk_across_processes(tmp_path):
    """Two processes on a loopback multicast bus (ttl=0: nothing leaves the machine): the simulated driver
    publishes status, F/T and images; the dry run hears them and sends no command."""
    import subprocess
    import sys
    import time

    from pydrake.lcm import DrakeLcm

    url = f"udpm://239.255.76.67:{7800 + os.getpid() % 100}?ttl=0"
    if not _loopback_multicast(url):
        pytest.skip("no loopback multicast on this machine")
    bin_dir = Path(sys.executable).parent
    driver = subprocess.Popen(
        [bin_dir / "vt-sim-driver", "--lcm-url", url, "--duration", "60"],
        cwd=tmp_path,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        bus, statuses = DrakeLcm(url), []
        bus.Subscribe("IIWA_STATUS", statuses.append)
        deadline = time.monotonic() + 60
        while not statuses and time.monotonic() < deadline and driver.poll() is None:
            bus.HandleSubscriptions(100)
        assert statuses, f"vt-sim-driver published no status: {driver.stderr.read() if driver.poll() else ''}"
        done = subprocess.run(
            [bin_dir / "vt-robot", "--lcm-url", url, "--dry-run", "1"],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=120,
        )
    finally:
        driver.kill()
        driver.wait()
    assert done.returncode == 0, done.stderr
    counts = {line.split()[0]: int(line.split()[1]) for line in done.stdout.splitlines()[1:] if "messages" in line}
    # 1 kHz status and F/T and 20 Hz images in real time, or at whatever pace this machine keeps (measured on
    # the 2 cores, beside a running evaluation: 754, 745 and 18 messages a second).
    assert counts["IIWA_STATUS"] > 100 and counts["WRIST_FT"] > 100 and counts["CAMERA_IMAGES"] > 2
    assert counts["IIWA_COMMAND"] == 0


def test_a_command_reaches_the_driver_one_status_period_after_the_status_it_answers(heuristic_bridge, scenario):
    """The message latency of the lockstep bridge, measured on every command of half a second."""
    from drake import lcmt_iiwa_command

    driver_time = heuristic_bridge.driver_simulator.get_context().get_time
    latency, positions = [], []

    def received(data):
        command = lcmt_iiwa_command.decode(data)
        latency.append(driver_time() - command.utime * 1e-6)
        positions.append(command.joint_position)

    heuristic_bridge.driver_lcm.Subscribe(scenario.hardware.command_channel, received)
    heuristic_bridge.run_episode(SEED, 0.5, calibrate=True)
    assert len(latency) >= 500
    np.testing.assert_allclose(latency, scenario.hardware.status_period, atol=2e-6)
    # Each command carries the measured positions beside the torques (drake-iiwa-driver reads them).
    assert all(len(q) == 7 for q in positions) and np.isfinite(positions).all()
