"""The hardware station's LeafSystems against closed forms (vt_drake/systems: the LCM decoders and encoder, the
arm's kinematics, the calibrated hole, the driver monitor, the stale gate)."""

import zlib

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image, lcmt_image_array
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator

from vt_drake.geometry import make_peg_hole
from vt_drake.scenario import load_scenario
from vt_drake.station import R_HE_INSERTED, R_WE_desired, controller_model
from vt_drake.systems.arm_kinematics import ArmKinematics
from vt_drake.systems.calibrated_hole import CalibratedHole
from vt_drake.systems.driver_monitor import DriverMonitor
from vt_drake.systems.episode_statistics import STATUS_LOST, stop_reason
from vt_drake.systems.force_torque_encoder import ForceTorqueEncoder
from vt_drake.systems.force_torque_window import ForceTorqueWindow
from vt_drake.systems.iiwa_command_decoder import IiwaCommandDecoder
from vt_drake.systems.iiwa_status_decoder import IiwaStatusDecoder
from vt_drake.systems.image_decoder import ImageDecoder
from vt_drake.systems.lcm_message import MessageError, Received, received_type
from vt_drake.systems.proprioception import Proprioception
from vt_drake.systems.stale_gate import StaleGate

RNG = np.random.default_rng(0)


def status(q, v, external, utime=1000, joints=7):
    message = lcmt_iiwa_status()
    message.utime, message.num_joints = utime, joints
    message.joint_position_measured, message.joint_velocity_estimated = list(q), list(v)
    message.joint_torque_external = list(external)
    for field in ("joint_position_commanded", "joint_position_ipo", "joint_torque_measured", "joint_torque_commanded"):
        setattr(message, field, [0.0] * joints)
    return message


def fixed(system, port: str, value, time: float = 0.0):
    context = system.CreateDefaultContext()
    context.SetTime(time)
    system.GetInputPort(port).FixValue(context, value)
    return context


def test_status_decoder_reads_the_joint_state_and_refuses_a_bad_status():
    decoder = IiwaStatusDecoder("IIWA_STATUS")
    q, v, external = RNG.normal(size=7), RNG.normal(size=7), RNG.normal(size=7)
    context = fixed(decoder, "lcmt_iiwa_status", Received(status(q, v, external, utime=1_234_567)))
    np.testing.assert_array_equal(decoder.GetOutputPort("joint_state").Eval(context), np.concatenate([q, v]))
    np.testing.assert_array_equal(decoder.GetOutputPort("torque_external").Eval(context), external)
    assert decoder.GetOutputPort("status_time").Eval(context)[0] == pytest.approx(1.234567)
    none = fixed(decoder, "lcmt_iiwa_status", Received())
    assert (
        decoder.GetOutputPort("status_time").Eval(none)[0] == -1
        and not decoder.GetOutputPort("joint_state").Eval(none).any()
    )
    v[2] = np.inf
    bad = fixed(decoder, "lcmt_iiwa_status", Received(status(q, v, external)))
    with pytest.raises(MessageError, match="IIWA_STATUS: joint_velocity_estimated is not finite"):
        decoder.GetOutputPort("joint_state").Eval(bad)
    six = fixed(decoder, "lcmt_iiwa_status", Received(status(q[:6], q[:6], q[:6], joints=6)))
    for port in ("joint_state", "torque_external", "status_time"):
        with pytest.raises(MessageError, match="num_joints 6"):
            decoder.GetOutputPort(port).Eval(six)


def command(torque, utime, joints=0):
    message = lcmt_iiwa_command()
    message.utime, message.num_joints, message.joint_position = utime, joints, [0.0] * joints
    message.num_torques, message.joint_torque = len(torque), list(torque)
    return message


def test_command_decoder_applies_a_command_until_it_expires():
    decoder = IiwaCommandDecoder("IIWA_COMMAND", timeout=0.05)
    torque = RNG.normal(size=7)
    for time, applied in ((0.1, True), (0.15, True), (0.1501, False)):
        context = fixed(decoder, "lcmt_iiwa_command", Received(command(torque, utime=100_000)), time)
        np.testing.assert_array_equal(decoder.GetOutputPort("torque").Eval(context), torque if applied else 0.0)
        assert decoder.GetOutputPort("expired").Eval(context)[0] == (not applied)
    assert not decoder.GetOutputPort("torque").Eval(fixed(decoder, "lcmt_iiwa_command", Received())).any()
    nan_position = command(torque, 0, joints=7)
    nan_position.joint_position = [0.0] * 6 + [np.nan]
    for bad, named in (
        (command(torque[:6], 0), "num_torques 6"),
        (command([np.nan] * 7, 0), "joint_torque"),
        (nan_position, "joint_position is not finite"),
    ):
        with pytest.raises(MessageError, match=named):
            decoder.GetOutputPort("torque").Eval(fixed(decoder, "lcmt_iiwa_command", Received(bad)))


def force_torque(reading, timestamp_us):
    message = lcmt_force_torque()
    message.timestamp = timestamp_us
    message.fx, message.fy, message.fz, message.tx, message.ty, message.tz = map(float, reading)
    return message


def test_force_torque_window_keeps_the_last_samples_oldest_first_and_their_age():
    window = ForceTorqueWindow("WRIST_FT", period=0.001, window=4)
    simulator = Simulator(window)
    context = simulator.get_mutable_context()
    port = window.get_input_port()
    readings = RNG.normal(size=(6, 6))
    port.FixValue(context, Received(force_torque(readings[0], 0)))
    simulator.Initialize()  # the initialisation sample
    for k in range(1, 6):  # a new reading every ms, sampled at the update of that instant
        port.FixValue(context, Received(force_torque(readings[k], k * 1000)))
        simulator.AdvanceTo(k * 0.001 + 1e-6)
    np.testing.assert_allclose(window.GetOutputPort("window").Eval(context).reshape(4, 6), readings[2:6])
    np.testing.assert_allclose(window.GetOutputPort("wrench").Eval(context), readings[5])
    simulator.AdvanceTo(0.0080001)  # no new reading for 3 ms: sampled again, 3 ms old
    np.testing.assert_allclose(window.GetOutputPort("wrench").Eval(context), readings[5])
    assert window.GetOutputPort("ft_age").Eval(context)[0] == pytest.approx(0.003, abs=2e-6)
    port.FixValue(context, Received(force_torque([np.nan] * 6, 9000)))
    with pytest.raises(MessageError, match="WRIST_FT: the reading"):
        simulator.AdvanceTo(0.0100001)


def test_force_torque_encoder_writes_the_reading_stamped_in_microseconds():
    encoder = ForceTorqueEncoder()
    wrench = RNG.normal(size=6)
    message = encoder.get_output_port().Eval(fixed(encoder, "wrench", wrench, time=1.2345))
    assert message.timestamp == 1_234_500
    np.testing.assert_array_equal([message.fx, message.fy, message.fz, message.tx, message.ty, message.tz], wrench)
    assert lcmt_force_torque.decode(message.encode()).fz == wrench[2]


def image_array(pixels, pixel_format, compress=False, utime=0):
    image = lcmt_image()
    image.height, image.width, channels = pixels.shape
    data = pixels.tobytes()
    image.row_stride = image.width * channels
    image.pixel_format, image.channel_type = pixel_format, lcmt_image.CHANNEL_TYPE_UINT8
    image.compression_method = (
        lcmt_image.COMPRESSION_METHOD_ZLIB if compress else lcmt_image.COMPRESSION_METHOD_NOT_COMPRESSED
    )
    image.data = zlib.compress(data) if compress else data
    image.size = len(image.data)
    message = lcmt_image_array()
    message.header.utime, message.num_images, message.images = utime, 1, [image]
    return message


def test_image_decoder_gives_the_rgb_of_raw_and_compressed_images_and_refuses_another_camera():
    decoder = ImageDecoder("CAMERA_IMAGES", 8, 6, period=0.001)
    rgba = RNG.integers(0, 256, size=(6, 8, 4), dtype=np.uint8)
    for pixels, pixel_format, compress in (
        (rgba, lcmt_image.PIXEL_FORMAT_RGBA, False),
        (np.ascontiguousarray(rgba[:, :, :3]), lcmt_image.PIXEL_FORMAT_RGB, True),
    ):
        context = fixed(decoder, "lcmt_image_array", Received(image_array(pixels, pixel_format, compress)))
        np.testing.assert_array_equal(decoder.GetOutputPort("rgb_image").Eval(context).data, rgba[:, :, :3])
    wide = fixed(decoder, "lcmt_image_array", Received(image_array(np.zeros((6, 9, 4), np.uint8), 7)))
    with pytest.raises(MessageError, match="CAMERA_IMAGES: a 9x6 image, the scenario's camera is 8x6"):
        decoder.GetOutputPort("rgb_image").Eval(wide)
    simulator = Simulator(decoder)  # the age: since the header time last changed, by this side's clock
    context = simulator.get_mutable_context()
    decoder.get_input_port().FixValue(context, Received(image_array(rgba, lcmt_image.PIXEL_FORMAT_RGBA, utime=5)))
    simulator.AdvanceTo(0.0305)
    assert decoder.GetOutputPort("image_age").Eval(context)[0] == pytest.approx(0.0305)


def test_a_message_that_is_not_its_type_is_named():
    with pytest.raises(MessageError, match="IIWA_STATUS: not a lcmt_iiwa_status message"):
        received_type(lcmt_iiwa_status, "IIWA_STATUS").decode(b"\x00" * 12)


@pytest.fixture(scope="module")
def arm():
    scenario = load_scenario("square")
    geometry = make_peg_hole(scenario.peg.shape, scenario.peg.size, scenario.peg.clearance, scenario.box.size)
    return scenario, *controller_model(scenario, geometry)


def test_arm_kinematics_gives_the_tip_that_forward_kinematics_does(arm):
    scenario, plant, arm_handles = arm
    kinematics = ArmKinematics(plant)
    proprio = Proprioception(plant, arm_handles.frame_E, R_WE_desired(scenario))
    q, v = np.asarray(scenario.robot.q_nominal) + RNG.normal(scale=0.1, size=7), RNG.normal(size=7)
    k_context = fixed(kinematics, "joint_state", np.concatenate([q, v]))
    p_context = proprio.CreateDefaultContext()
    for name in ("body_poses", "body_spatial_velocities"):
        proprio.GetInputPort(name).FixValue(p_context, kinematics.GetOutputPort(name).Eval(k_context))
    plant_context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(plant_context, np.concatenate([q, v]))
    X_WE = arm_handles.frame_E.CalcPoseInWorld(plant_context)
    V_WE = arm_handles.frame_E.CalcSpatialVelocityInWorld(plant_context)
    pose = proprio.GetOutputPort("ee_pose").Eval(p_context)
    np.testing.assert_allclose(pose[:3], X_WE.translation(), atol=1e-12)
    np.testing.assert_allclose(RotationMatrix(Quaternion(pose[3:])).matrix(), X_WE.rotation().matrix(), atol=1e-12)
    velocity = proprio.GetOutputPort("ee_velocity").Eval(p_context)
    np.testing.assert_allclose(velocity, np.concatenate([V_WE.translational(), V_WE.rotational()]), atol=1e-12)


def test_calibrated_hole_is_the_tip_in_the_calibrated_hole_frame():
    hole = CalibratedHole([0.6, 0.05, 0.04], yaw=0.3, R_HE_reference=R_HE_INSERTED)
    X_WE = RigidTransform(RollPitchYaw(0.05, np.pi - 0.02, 0.3), [0.61, 0.04, 0.07])
    pose = np.concatenate([X_WE.translation(), X_WE.rotation().ToQuaternion().wxyz()])
    context = fixed(hole, "ee_pose", pose)
    X_WH = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.6, 0.05, 0.04])
    X_HE = X_WH.inverse() @ X_WE
    s = hole.get_output_port().Eval(context)
    np.testing.assert_allclose(s[:3], X_HE.translation(), atol=1e-12)
    np.testing.assert_allclose(RotationMatrix(Quaternion(s[3:])).matrix(), X_HE.rotation().matrix(), atol=1e-12)
    hole.set_hole(context, [0.5, 0.0, 0.04])  # calibrated again
    expected = RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.5, 0.0, 0.04]).inverse() @ X_WE
    np.testing.assert_allclose(hole.get_output_port().Eval(context)[:3], expected.translation(), atol=1e-12)


def run_monitor(stamps, external, until):
    """A DriverMonitor fed ``stamps(t)`` and ``external(t)`` each ms until ``until``: (stop, peak)."""
    monitor = DriverMonitor(0.001, timeout=0.01, torque_limits=[60, 60, 60, 30, 12, 12, 6])
    simulator = Simulator(monitor)
    context = simulator.get_mutable_context()
    for k in range(round(until / 0.001) + 1):
        t = k * 0.001
        monitor.GetInputPort("status_time").FixValue(context, [stamps(t)])
        monitor.GetInputPort("torque_external").FixValue(context, external(t))
        status = simulator.AdvanceTo(t + 1e-6)
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            break
    return monitor.GetOutputPort("protective_stop").Eval(context), monitor.GetOutputPort("peak_external_torque").Eval(
        context
    )


def test_driver_monitor_stops_on_a_lost_status_and_on_the_drivers_limits():
    quiet = np.zeros(7)
    stop, _ = run_monitor(lambda t: t, lambda t: quiet, 0.5)  # a status every ms: no stop
    assert stop_reason(stop) is None
    stop, _ = run_monitor(lambda t: min(t, 0.2), lambda t: quiet, 0.5)  # the last new status at 0.2 s
    assert stop[0] == STATUS_LOST and stop[1] == pytest.approx(0.211) and stop[2] == pytest.approx(0.011)
    torque = np.array([0, 0, 0, 0, 0, 13.0, 0])  # joint 6 over its 12 N·m from 0.1 s
    stop, peak = run_monitor(lambda t: t, lambda t: torque * (t >= 0.1), 0.5)
    assert stop_reason(stop) == "joint 6: 13.0 N·m at 0.100 s" and peak[5] == 13.0


@pytest.mark.parametrize(
    "ft_age, image_age, camera, held",
    [(0.001, 0.05, True, False), (0.006, 0.05, True, True), (0.001, 0.2, True, True), (0.001, np.inf, False, False)],
)
def test_stale_gate_holds_the_action_while_a_sensor_is_late(ft_age, image_age, camera, held):
    gate = StaleGate(ft_timeout=0.005, camera_timeout=0.15, camera=camera)
    context = fixed(gate, "action", [0.01, -0.02, 0.003])
    gate.GetInputPort("ft_age").FixValue(context, [ft_age])
    gate.GetInputPort("image_age").FixValue(context, [image_age])
    np.testing.assert_array_equal(gate.GetOutputPort("gated").Eval(context), 0.0 if held else [0.01, -0.02, 0.003])
    assert gate.GetOutputPort("stale").Eval(context).any() == held
