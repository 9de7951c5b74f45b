"""The station on a real iiwa: the same ports, computed from Drake's iiwa driver messages over LCM; and a
simulated driver that speaks those messages (docs/hardware.md).

``build_hardware_station(scenario, lcm)`` is the arm side: the trajectory interpolator, the impedance law and
the OSC of the simulated station, reading the joint state and external torques of ``IIWA_STATUS``, the wrist
F/T of an ``lcmt_force_torque`` channel and the camera of an ``lcmt_image_array`` channel, and sending
torque-only ``IIWA_COMMAND`` at the status rate (the OSC's torque less the gravity the cabinet compensates).
It exports the station's ports that a robot has (``HARDWARE_PORTS``); the plant's truth (the task's stage,
contact, the peg's pose in the hole, peak contact forces) has no port, and a policy that reads one is refused
by name. ``build_sim_driver(scenario, lcm)`` is the other side: the simulated plant behind Drake's
``SimIiwaDriver`` (torque-only: gravity compensation added, the effort limits applied), publishing status,
F/T and images at their rates, expiring stale commands, and stopping at the driver's external-torque limits
as drake-iiwa-driver's "unsafe state" does (nothing is published after the status that trips it). ``Bridge``
runs the two in lockstep, connected by nothing but LCM messages (two ``memq://`` buses and a wire that
forwards the channels, where a test drops, delays or corrupts a message).
"""

import contextlib
import copy
import dataclasses

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status, lcmt_image_array
from pydrake.common import RandomGenerator
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import IiwaCommandSender, IiwaControlMode, IiwaDriver, IiwaStatusSender, SimIiwaDriver
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, Demultiplexer, Gain, LogVectorOutput
from pydrake.systems.sensors import ImageToLcmImageArrayT, PixelType

from vt_drake.geometry import make_peg_hole
from vt_drake.policies import make_policy
from vt_drake.recording.recorder import McapRecorder
from vt_drake.scenario import Scenario
from vt_drake.station import (
    R_HE_INSERTED,
    R_WE_desired,
    Station,
    add_camera,
    add_controllers,
    add_plant_monitor,
    add_task_reward,
    add_world,
    controller_model,
)
from vt_drake.systems.arm_kinematics import ArmKinematics
from vt_drake.systems.calibrated_hole import CalibratedHole
from vt_drake.systems.driver_monitor import DriverMonitor
from vt_drake.systems.episode_statistics import stop_reason
from vt_drake.systems.force_torque_encoder import ForceTorqueEncoder
from vt_drake.systems.force_torque_window import ForceTorqueWindow
from vt_drake.systems.iiwa_command_decoder import IiwaCommandDecoder
from vt_drake.systems.iiwa_status_decoder import IiwaStatusDecoder
from vt_drake.systems.image_decoder import ImageDecoder
from vt_drake.systems.lcm_message import received_type
from vt_drake.systems.proprioception import Proprioception
from vt_drake.systems.stale_gate import StaleGate
from vt_drake.systems.task_reward import Stage

# What the hardware station exports (the station's names where the signal is the same; ``hardware.*`` its own).
HARDWARE_PORTS = {
    "inputs": ["policy.action"],
    "outputs": [
        "camera.rgb",
        "ft.wrench",
        "ft.window",
        "robot.ee_pose",
        "robot.ee_velocity",
        "robot.joint_state",
        "task.peak_external_torque",
        "task.protective_stop",
        "control.desired_state",
        "control.target",
        "control.acceleration",
        "control.torque",
        "control.saturated",
        "hardware.command_torque",
        "hardware.stale",
        "hardware.status_time",
        "hardware.ft_age",
        "hardware.image_age",
    ],
}
CALIBRATED_PORTS = ["task.peg_in_hole"]  # with scenario.hardware.hole_position only


def _subscriber(builder, channel: str, lcm_type, lcm, name: str):
    """A subscriber that decodes in Python into ``Received`` (Drake's C++ receivers abort the process on a wrong
    joint count; our decoders name the problem)."""
    system = LcmSubscriberSystem.Make(channel=channel, lcm_type=received_type(lcm_type, channel), lcm=lcm)
    return builder.AddNamedSystem(name, system)


@dataclasses.dataclass(frozen=True)
class HardwareStation:
    """The arm side's diagram and its model of the arm."""

    diagram: object
    scenario: Scenario
    controller_plant: object
    controller_arm: object


def build_hardware_station(scenario: Scenario, lcm, camera: bool = True) -> HardwareStation:
    """The arm side (module docstring) on the ``lcm`` bus (a ``DrakeLcm``); ``camera``: the policy reads the
    camera, so a late image holds it (``StaleGate``)."""
    hardware = scenario.hardware
    builder = DiagramBuilder()
    add = builder.AddNamedSystem
    geometry = make_peg_hole(scenario.peg.shape, scenario.peg.size, scenario.peg.clearance, scenario.box.size)
    controller_plant, controller_arm = controller_model(scenario, geometry)

    status = _subscriber(builder, hardware.status_channel, lcmt_iiwa_status, lcm, "status_subscriber")
    decoder = add("status_decoder", IiwaStatusDecoder(hardware.status_channel))
    builder.Connect(status.get_output_port(), decoder.get_input_port())
    joint_state = decoder.GetOutputPort("joint_state")
    kinematics = add("arm_kinematics", ArmKinematics(controller_plant))
    builder.Connect(joint_state, kinematics.get_input_port())
    proprio = add("proprioception", Proprioception(controller_plant, controller_arm.frame_E, R_WE_desired(scenario)))
    for name in ("body_poses", "body_spatial_velocities"):
        builder.Connect(kinematics.GetOutputPort(name), proprio.GetInputPort(name))
    interpolator, impedance, osc = add_controllers(
        builder, scenario, controller_plant, controller_arm, proprio, joint_state
    )

    # The cabinet compensates gravity in torque-only mode: command the OSC's torque less gravity's share.
    gravity = add("gravity_compensation", InverseDynamics(controller_plant, InverseDynamics.kGravityCompensation))
    builder.Connect(joint_state, gravity.get_input_port_estimated_state())
    minus = add("minus_gravity", Gain(-1.0, 7))
    builder.Connect(gravity.get_output_port_generalized_force(), minus.get_input_port())
    command_torque = add("command_torque", Adder(2, 7))
    builder.Connect(osc.GetOutputPort("torque"), command_torque.get_input_port(0))
    builder.Connect(minus.get_output_port(), command_torque.get_input_port(1))
    # The message carries the measured positions beside the torques: drake-iiwa-driver reads a position from
    # every command, in torque mode too (where the zero joint gains make it inert), and a torque-only message
    # has none (Drake's sender sends num_joints 0, which that driver reads past the end of).
    sender = add("command_sender", IiwaCommandSender(7, IiwaControlMode.kPositionAndTorque))
    measured = add("measured_position", Demultiplexer([7, 7]))
    builder.Connect(joint_state, measured.get_input_port())
    builder.Connect(measured.get_output_port(0), sender.GetInputPort("position"))
    builder.Connect(command_torque.get_output_port(), sender.GetInputPort("torque"))
    builder.Connect(decoder.GetOutputPort("status_time"), sender.GetInputPort("time"))  # answers that status
    publisher = LcmPublisherSystem.Make(
        channel=hardware.command_channel,
        lcm_type=lcmt_iiwa_command,
        lcm=lcm,
        publish_period=hardware.status_period,
        use_cpp_serializer=True,
    )
    builder.Connect(sender.get_output_port(), add("command_publisher", publisher).get_input_port())

    ft_subscriber = _subscriber(builder, hardware.ft_channel, lcmt_force_torque, lcm, "ft_subscriber")
    ft = add("ft_window", ForceTorqueWindow(hardware.ft_channel, scenario.ft.period, scenario.ft.window))
    builder.Connect(ft_subscriber.get_output_port(), ft.get_input_port())
    image_subscriber = _subscriber(builder, hardware.camera_channel, lcmt_image_array, lcm, "camera_subscriber")
    image = add(
        "image_decoder",
        ImageDecoder(hardware.camera_channel, scenario.camera.width, scenario.camera.height, hardware.status_period),
    )
    builder.Connect(image_subscriber.get_output_port(), image.get_input_port())

    monitor = add(
        "driver_monitor",
        DriverMonitor(hardware.status_period, hardware.status_timeout, scenario.safety.external_torque_limits),
    )
    builder.Connect(decoder.GetOutputPort("status_time"), monitor.GetInputPort("status_time"))
    builder.Connect(decoder.GetOutputPort("torque_external"), monitor.GetInputPort("torque_external"))
    gate = add("stale_gate", StaleGate(hardware.ft_timeout, hardware.camera_timeout, camera))
    builder.Connect(ft.GetOutputPort("ft_age"), gate.GetInputPort("ft_age"))
    builder.Connect(image.GetOutputPort("image_age"), gate.GetInputPort("image_age"))
    builder.Connect(gate.GetOutputPort("gated"), interpolator.GetInputPort("action"))
    builder.ExportInput(gate.GetInputPort("action"), "policy.action")

    exports = {
        "camera.rgb": image.GetOutputPort("rgb_image"),
        "ft.wrench": ft.GetOutputPort("wrench"),
        "ft.window": ft.GetOutputPort("window"),
        "robot.ee_pose": proprio.GetOutputPort("ee_pose"),
        "robot.ee_velocity": proprio.GetOutputPort("ee_velocity"),
        "robot.joint_state": joint_state,
        "task.peak_external_torque": monitor.GetOutputPort("peak_external_torque"),
        "task.protective_stop": monitor.GetOutputPort("protective_stop"),
        "control.desired_state": interpolator.GetOutputPort("desired_state"),
        "control.target": interpolator.GetOutputPort("target"),
        "control.acceleration": impedance.GetOutputPort("acceleration"),
        "control.torque": osc.GetOutputPort("torque"),
        "control.saturated": osc.GetOutputPort("saturation"),
        "hardware.command_torque": command_torque.get_output_port(),
        "hardware.stale": gate.GetOutputPort("stale"),
        "hardware.status_time": decoder.GetOutputPort("status_time"),
        "hardware.ft_age": ft.GetOutputPort("ft_age"),
        "hardware.image_age": image.GetOutputPort("image_age"),
    }
    assert list(exports) == HARDWARE_PORTS["outputs"]
    if hardware.hole_position:
        hole = add("calibrated_hole", CalibratedHole(hardware.hole_position, scenario.box.yaw, R_HE_INSERTED))
        builder.Connect(proprio.GetOutputPort("ee_pose"), hole.get_input_port())
        exports["task.peg_in_hole"] = hole.get_output_port()
    for name, port in exports.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("hardware_station")
    return HardwareStation(diagram, scenario, controller_plant, controller_arm)


def build_sim_driver(scenario: Scenario, lcm) -> Station:
    """The simulated arm behind the driver's messages (module docstring), as a ``Station`` (its handles reset
    it: ``sample_initial_state``). It exports the plant's truth for tests and tables (``task.stage``,
    ``task.peak_contact_force``, ``task.protective_stop``: the driver's stop) and ``driver.expired``."""
    hardware = scenario.hardware
    builder = DiagramBuilder()
    add = builder.AddNamedSystem
    world = add_world(builder, scenario)
    plant, arm = world.plant, world.arm
    controller_plant, controller_arm = controller_model(scenario, world.geometry)
    config = IiwaDriver(
        control_mode="torque_only",
        ext_joint_filter_tau=hardware.ext_joint_filter_tau,
        lcm_status_period=hardware.status_period,
    )
    driver = add("iiwa_driver", SimIiwaDriver(config, controller_plant))
    builder.Connect(plant.get_state_output_port(arm.instance), driver.GetInputPort("state"))
    builder.Connect(
        plant.get_generalized_contact_forces_output_port(arm.instance),
        driver.GetInputPort("generalized_contact_forces"),
    )
    builder.Connect(driver.GetOutputPort("actuation"), plant.get_actuation_input_port(arm.instance))
    commands = _subscriber(builder, hardware.command_channel, lcmt_iiwa_command, lcm, "command_subscriber")
    decoder = add("command_decoder", IiwaCommandDecoder(hardware.command_channel, hardware.command_timeout))
    builder.Connect(commands.get_output_port(), decoder.get_input_port())
    builder.Connect(decoder.GetOutputPort("torque"), driver.GetInputPort("torque"))

    def publish(name: str, channel: str, lcm_type, port, period: float):
        # Drake's senders (status, images) make C++ messages; our F/T encoder a Python one.
        publisher = LcmPublisherSystem.Make(
            channel=channel,
            lcm_type=lcm_type,
            lcm=lcm,
            publish_period=period,
            use_cpp_serializer=lcm_type is not lcmt_force_torque,
        )
        builder.Connect(port, add(name, publisher).get_input_port())

    status = add("status_sender", IiwaStatusSender(7))
    for name in ("position_commanded", "position_measured", "velocity_estimated", "torque_commanded"):
        builder.Connect(driver.GetOutputPort(name), status.GetInputPort(name))
    builder.Connect(driver.GetOutputPort("torque_measured"), status.GetInputPort("torque_measured"))
    builder.Connect(driver.GetOutputPort("torque_external"), status.GetInputPort("torque_external"))
    publish(
        "status_publisher", hardware.status_channel, lcmt_iiwa_status, status.get_output_port(), hardware.status_period
    )

    # The F/T sensor, the plant's truth, and the driver's stop (on the torque it publishes, as the real driver
    # checks it).
    no_saturation = add("no_saturation", ConstantVectorSource([0.0])).get_output_port()
    limits = dataclasses.replace(scenario.safety, max_contact_force=0.0)
    monitor = add_plant_monitor(
        builder,
        world,
        dataclasses.replace(scenario, safety=limits),
        no_saturation,
        driver.GetOutputPort("torque_external"),
    )
    encoder = add("ft_encoder", ForceTorqueEncoder())
    builder.Connect(monitor.GetOutputPort("wrench"), encoder.get_input_port())
    publish("ft_publisher", hardware.ft_channel, lcmt_force_torque, encoder.get_output_port(), scenario.ft.period)
    camera, _ = add_camera(builder, world, scenario.camera)
    images = add("image_encoder", ImageToLcmImageArrayT())
    images.DeclareImageInputPort[PixelType.kRgba8U]("color")
    builder.Connect(camera.color_image_output_port(), images.GetInputPort("color"))
    publish(
        "camera_publisher",
        hardware.camera_channel,
        lcmt_image_array,
        images.image_array_t_msg_output_port(),
        1.0 / scenario.camera.fps,
    )

    reward = add_task_reward(builder, world, scenario)
    builder.Connect(monitor.GetOutputPort("step_peak_contact_force"), reward.GetInputPort("step_contact_force"))
    builder.ExportOutput(reward.GetOutputPort("stage"), "task.stage")
    builder.ExportOutput(reward.GetOutputPort("peg_in_hole"), "task.peg_in_hole")
    builder.ExportOutput(monitor.GetOutputPort("peak_contact_force"), "task.peak_contact_force")
    builder.ExportOutput(monitor.GetOutputPort("peak_external_torque"), "task.peak_external_torque")
    builder.ExportOutput(monitor.GetOutputPort("protective_stop"), "task.protective_stop")
    builder.ExportOutput(decoder.GetOutputPort("expired"), "driver.expired")
    builder.ExportOutput(driver.GetOutputPort("torque_commanded"), "driver.torque_commanded")
    builder.ExportOutput(plant.get_state_output_port(arm.instance), "robot.joint_state")
    diagram = builder.Build()
    diagram.set_name("sim_driver")
    return Station(diagram, scenario, plant, controller_plant, arm, controller_arm, world.box, world.geometry)


def connect_policy(builder, station_diagram, policy_system) -> None:
    """Wires every input of ``policy_system`` from the hardware station's output of the same name; an input that
    only the simulator has (the plant's truth) is refused by name."""
    outputs = {station_diagram.get_output_port(i).get_name() for i in range(station_diagram.num_output_ports())}
    for i in range(policy_system.num_input_ports()):
        name = policy_system.get_input_port(i).get_name()
        if name not in outputs:
            hint = "; set hardware.hole_position (the cell's calibration)" if name in CALIBRATED_PORTS else ""
            raise ValueError(
                f"policy input {name!r}: the hardware station has no such port (only the simulator knows it){hint}; "
                f"it has {sorted(outputs)}"
            )
        builder.Connect(station_diagram.GetOutputPort(name), policy_system.get_input_port(i))
    builder.Connect(policy_system.GetOutputPort("action"), station_diagram.GetInputPort("policy.action"))


def build_arm_side(scenario: Scenario, policy, lcm, record: bool = False):
    """(diagram, hardware station, stale log, recorder): the hardware station and the policy (a name of
    ``policies.make_policy`` or a System), every station output exported under its name, the ``hardware.stale``
    flags logged at the policy rate, and with ``record`` an ``McapRecorder`` of the station's topics (the
    simulator's truth absent: ``recording.topics.Topic.truth``), else None."""
    policy_system = make_policy(policy, scenario) if isinstance(policy, str) else policy
    reads_camera = any(
        policy_system.get_input_port(i).get_name() == "camera.rgb" for i in range(policy_system.num_input_ports())
    )
    station = build_hardware_station(scenario, lcm, camera=reads_camera)
    builder = DiagramBuilder()
    builder.AddNamedSystem("station", station.diagram)
    builder.AddNamedSystem("policy", policy_system)
    connect_policy(builder, station.diagram, policy_system)
    for i in range(station.diagram.num_output_ports()):
        port = station.diagram.get_output_port(i)
        builder.ExportOutput(port, port.get_name())
    policy_outputs = {"policy.action": policy_system.GetOutputPort("action")}
    if policy_system.HasOutputPort("features"):
        policy_outputs["policy.features"] = policy_system.GetOutputPort("features")
    for name, port in policy_outputs.items():
        builder.ExportOutput(port, name)
    recorder = None
    if record:
        ports = {name: station.diagram.GetOutputPort(name) for name in HARDWARE_PORTS["outputs"]} | policy_outputs
        if station.diagram.HasOutputPort("task.peg_in_hole"):
            ports["task.peg_in_hole"] = station.diagram.GetOutputPort("task.peg_in_hole")
        recorder = builder.AddNamedSystem("recorder", McapRecorder(ports, scenario, {}))
        for i in range(recorder.num_input_ports()):
            builder.Connect(ports[recorder.get_input_port(i).get_name()], recorder.get_input_port(i))
    stale_log = LogVectorOutput(
        station.diagram.GetOutputPort("hardware.stale"), builder, publish_period=scenario.control.policy_period
    )
    diagram = builder.Build()
    diagram.set_name("arm_side")
    return diagram, station, stale_log, recorder


class Wire:
    """Forwards ``channels`` from the ``source`` bus to the ``target`` bus when ``source`` is handled; ``fault``
    (``fault(channel, data, time) -> bytes | None``, time the sender's) may drop (None), keep or replace a
    message: what a network, a dead sensor or a bad driver does, for tests."""

    def __init__(self, source, target, channels, clock):
        self.fault = None
        self._target, self._clock = target, clock
        for channel in channels:
            source.Subscribe(channel, lambda data, channel=channel: self._forward(channel, data))

    def _forward(self, channel: str, data: bytes) -> None:
        if self.fault is not None:
            data = self.fault(channel, data, self._clock())
            if data is None:
                return
        self._target.Publish(channel, data)


@dataclasses.dataclass(frozen=True)
class BridgeResult:
    """A bridge episode: the arm side's outcome, and the simulated plant's truth behind it."""

    seed: int
    outcome: str  # completed, stopped (the arm side stopped: the driver's stop, a lost status), or the stage
    stage: Stage  # the plant's furthest stage (truth)
    completion_time: float | None  # s (plant truth)
    arm_stop: str | None  # why the arm side stopped (``stop_reason``), None if it did not
    driver_stop: str | None  # the simulated driver's unsafe state, None if it did not trip
    peak_contact_force: float  # N (plant truth, every plant step)
    peak_external_torque: np.ndarray  # N·m per joint, as the driver published them
    stale_steps: int  # policy steps the policy was held for a late F/T reading or image
    expired: bool  # the driver's last command had expired at the end (it runs on past an arm side's stop)
    final_time: float  # s


class Bridge:
    """The arm side and the simulated driver, each on its own LCM bus and Simulator, stepped in lockstep one
    status period at a time; only the wires between the buses connect them (module docstring).

    Per period: the driver advances (applying the newest command it has received) and publishes; the arm side
    advances (acting on the newest status it has received) and publishes its command; then the messages cross.
    So a command reaches the plant one status period after the status it answers (the direct loop: none)."""

    def __init__(self, scenario: Scenario, policy="heuristic", record: bool = False):
        hardware = scenario.hardware
        self.scenario = scenario
        self.driver_lcm, self.arm_lcm = DrakeLcm("memq://"), DrakeLcm("memq://")
        self.driver = build_sim_driver(scenario, self.driver_lcm)
        self.arm_diagram, self.arm, self._stale_log, self.recorder = build_arm_side(
            scenario, policy, self.arm_lcm, record
        )
        self.driver_simulator = Simulator(self.driver.diagram)
        self.arm_simulator = Simulator(self.arm_diagram)
        ApplySimulatorConfig(scenario.simulator_config, self.arm_simulator)
        # The driver's one continuous state is its external-torque filter: one explicit Euler step per status
        # period integrates it (stable for a period up to twice the filter's time constant) at a third of the
        # error-controlled RK3's calls into the command decoder and the plant's outputs.
        driver_config = copy.copy(scenario.simulator_config)
        driver_config.integration_scheme = "explicit_euler"
        driver_config.max_step_size = hardware.status_period
        driver_config.use_error_control = False
        ApplySimulatorConfig(driver_config, self.driver_simulator)
        driver_time = self.driver_simulator.get_context().get_time
        arm_time = self.arm_simulator.get_context().get_time
        upstream = (hardware.status_channel, hardware.ft_channel, hardware.camera_channel)
        self.to_arm = Wire(self.driver_lcm, self.arm_lcm, upstream, driver_time)
        self.to_driver = Wire(self.arm_lcm, self.driver_lcm, (hardware.command_channel,), arm_time)

    def _cross(self) -> None:
        """Every message published so far crosses its wire and reaches its subscribers."""
        for bus in (self.driver_lcm, self.arm_lcm, self.driver_lcm, self.arm_lcm):
            while bus.HandleSubscriptions(0) > 0:
                pass

    def _start(self, seed: int, calibrate: bool) -> None:
        """Both sides at time 0: the driver's plant from ``seed`` (the direct loop's box and start), its first
        messages across, then the arm side initialised on them. The arm side's random sources (a learned
        policy's noise) take their numbers from the seed's generator before the box and the start are drawn,
        as they do in the direct loop's one diagram (``ClosedLoop.reset``): so a seed is one episode in both."""
        driver_context, arm_context = (
            self.driver_simulator.get_mutable_context(),
            self.arm_simulator.get_mutable_context(),
        )
        driver_context.SetTime(0.0)
        generator = RandomGenerator(seed)
        self.driver.diagram.SetRandomContext(driver_context, generator)
        self.arm_diagram.SetRandomContext(arm_context, generator)
        self.driver.sample_initial_state(driver_context, generator)
        self.driver_simulator.Initialize()
        self.driver.diagram.ForcedPublish(driver_context)  # the driver's first status, F/T and image
        self._cross()  # reach the arm side before it initialises
        arm_context.SetTime(0.0)
        self._stale_log.FindMutableLog(arm_context).Clear()
        if calibrate:
            plant_context = self.driver.plant.GetMyContextFromRoot(driver_context)
            p_WH = self.driver.box.frame_H.CalcPoseInWorld(plant_context).translation()
            hole = self.arm.diagram.GetSubsystemByName("calibrated_hole")
            hole.set_hole(hole.GetMyMutableContextFromRoot(arm_context), p_WH)

    def _step_until_done(self, duration: float, settle: float) -> float | None:
        """Lockstep periods until the insertion has been held ``settle`` s (plant truth), ``duration`` passes
        uncompleted, or the arm side stops (the driver runs on until the last command has expired); returns
        when the insertion completed (None: it did not)."""
        period = self.scenario.hardware.status_period
        driver_context = self.driver_simulator.get_context()
        stage_port = self.driver.diagram.GetOutputPort("task.stage")
        completed_at, driver_running, ticks = None, True, 0
        self.arm_simulator.Initialize()
        while True:
            ticks += 1
            now = ticks * period
            if driver_running:
                status = self.driver_simulator.AdvanceTo(now)
                driver_running = status.reason() != status.ReturnReason.kReachedTerminationCondition
            arm_status = self.arm_simulator.AdvanceTo(now)
            if arm_status.reason() == arm_status.ReturnReason.kReachedTerminationCondition:
                if driver_running:  # the arm side commands no more; the driver's last command expires
                    self.driver_simulator.AdvanceTo(now + self.scenario.hardware.command_timeout + 2 * period)
                return completed_at
            self._cross()
            if completed_at is None and stage_port.Eval(driver_context)[0] >= Stage.COMPLETED:
                completed_at = driver_context.get_time()
            done = now >= completed_at + settle - 1e-9 if completed_at is not None else now >= duration - 1e-9
            if done:
                return completed_at

    def run_episode(
        self, seed: int, duration: float, settle: float = 0.0, calibrate: bool = False, sink=None
    ) -> BridgeResult:
        """One episode from ``seed`` (the same box and start as the direct loop's ``run_episode``): at most
        ``duration`` s to complete, then ``settle`` s more in control, or until either side stops. ``calibrate``:
        the arm side's calibrated hole (``hardware.hole_position``) set to where the episode's box put it, as a
        cell calibrates the hole before an episode. ``sink`` (an ``McapSink``; the bridge built with
        ``record``): the arm side's topics recorded, as a hardware episode's would be."""
        if sink is not None and self.recorder is None:
            raise ValueError("Bridge.run_episode: a sink needs a bridge built with record=True")
        self._start(seed, calibrate)
        driver_context, arm_context = self.driver_simulator.get_context(), self.arm_simulator.get_context()
        recording = self.recorder.episode(sink, seed, arm_context) if self.recorder else contextlib.nullcontext({})
        with recording as summary:
            completed_at = self._step_until_done(duration, settle)
            driver = self.driver.diagram
            stage = Stage(int(driver.GetOutputPort("task.stage").Eval(driver_context)[0]))
            arm_stop = stop_reason(self.arm_diagram.GetOutputPort("task.protective_stop").Eval(arm_context))
            driver_stop = stop_reason(driver.GetOutputPort("task.protective_stop").Eval(driver_context))
            stale = self._stale_log.FindLog(arm_context).data()
            result = BridgeResult(
                seed=seed,
                outcome="stopped" if arm_stop or driver_stop else stage.name.lower(),
                stage=stage,
                completion_time=completed_at,
                arm_stop=arm_stop,
                driver_stop=driver_stop,
                peak_contact_force=float(driver.GetOutputPort("task.peak_contact_force").Eval(driver_context)[0]),
                peak_external_torque=np.array(
                    self.arm_diagram.GetOutputPort("task.peak_external_torque").Eval(arm_context)
                ),
                stale_steps=int(stale.any(axis=0).sum()) if stale.size else 0,
                expired=bool(driver.GetOutputPort("driver.expired").Eval(driver_context)[0]),
                final_time=arm_context.get_time(),
            )
            # What the arm side knows: its stop, and the held steps (the outcome is the plant's, on hardware unknown).
            summary |= {"outcome": "stopped" if arm_stop else "ended", "stale_steps": result.stale_steps}
            if arm_stop:
                summary["stop"] = arm_stop
        return result


def listen(lcm, hardware, seconds: float, clock) -> dict[str, int]:
    """Messages seen on each of the scenario's channels (``hardware``: its ``HardwareConfig``) in ``seconds``
    of ``clock`` (a ``time.monotonic``), commanding nothing: vt-robot's dry run."""
    channels = (
        hardware.status_channel,
        hardware.command_channel,
        hardware.ft_channel,
        hardware.camera_channel,
    )
    counts = dict.fromkeys(channels, 0)
    for channel in channels:
        lcm.Subscribe(channel, lambda data, channel=channel: counts.__setitem__(channel, counts[channel] + 1))
    end = clock() + seconds
    while (left := end - clock()) > 0:
        lcm.HandleSubscriptions(max(1, min(100, round(1000 * left))))
    return counts


def _realtime(system, lcm):
    """(simulator, root context): ``system`` beside an ``LcmInterfaceSystem`` that delivers ``lcm``'s
    messages while it runs, paced at real time."""
    from pydrake.systems.lcm import LcmInterfaceSystem

    builder = DiagramBuilder()
    builder.AddNamedSystem("system", system)
    builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
    simulator = Simulator(builder.Build())
    simulator.set_target_realtime_rate(1.0)
    return simulator, simulator.get_mutable_context()


@dataclasses.dataclass(frozen=True)
class RobotRun:
    """The arm side on a real bus, connected to a driver that is publishing (``connect_robot``)."""

    scenario: Scenario
    diagram: object
    stale_log: object
    recorder: object
    simulator: object
    root: object


# s: drake-iiwa-driver refuses (throws) a command within this time of its first status (--start_command_guard).
START_COMMAND_GUARD = 0.25


def connect_robot(scenario: Scenario, policy, lcm, wait: float, clock, record: bool = False) -> RobotRun:
    """The arm side on the ``lcm`` bus, once the driver's first status has arrived (and the F/T's, and the
    camera's when the policy reads it) within ``wait`` s of ``clock``, else a ValueError naming what is
    missing; and at least ``START_COMMAND_GUARD`` after the first status seen, so that the first command
    cannot fall in the driver's guard time. ``record``: with an ``McapRecorder``."""
    diagram, station, stale_log, recorder = build_arm_side(scenario, policy, lcm, record)
    hardware = scenario.hardware
    camera = station.diagram.GetSubsystemByName("stale_gate").reads_camera
    needed = {hardware.status_channel, hardware.ft_channel} | ({hardware.camera_channel} if camera else set())
    seen, first_status = set(), []

    def heard(channel):
        if channel == hardware.status_channel and not first_status:
            first_status.append(clock())
        seen.add(channel)

    for channel in needed:
        lcm.Subscribe(channel, lambda data, channel=channel: heard(channel))
    end = clock() + wait
    while (needed - seen and clock() < end) or (first_status and clock() < first_status[0] + START_COMMAND_GUARD):
        lcm.HandleSubscriptions(10)
    if needed - seen:
        raise ValueError(
            f"no {', '.join(sorted(needed - seen))} within {wait:g} s on {lcm.get_lcm_url()}: is the driver "
            "(drake-iiwa-driver or vt-sim-driver) running on this URL, and the F/T and camera publishers "
            "(docs/hardware.md)?"
        )
    simulator, root = _realtime(diagram, lcm)
    return RobotRun(scenario, diagram, stale_log, recorder, simulator, root)


def run_robot(run: RobotRun, duration: float, sink=None) -> dict:
    """The policy in real time for ``duration`` s or until the arm side stops (``DriverMonitor``); returns
    what the arm side knows (its stop, the held steps, the peak external torques). ``sink``: an
    ``McapSink`` recording the episode (the run connected with ``record``)."""
    diagram, root = run.diagram, run.root
    context = diagram.GetMyMutableContextFromRoot(root)
    recording = run.recorder.episode(sink, run.scenario.random_seed, root) if sink else contextlib.nullcontext({})
    with recording as summary:
        run.simulator.Initialize()
        run.simulator.AdvanceTo(duration)
        stop = stop_reason(diagram.GetOutputPort("task.protective_stop").Eval(context))
        stale = run.stale_log.FindLog(root).data()
        summary |= {"outcome": "stopped" if stop else "ended", "stale_steps": int(stale.any(axis=0).sum())}
        if stop:
            summary["stop"] = stop
        peak = diagram.GetOutputPort("task.peak_external_torque").Eval(context)
        return summary | {"peak_external_torque": [round(float(t), 2) for t in peak], "time": context.get_time()}


def run_sim_driver(scenario: Scenario, lcm, seed: int, duration: float) -> dict:
    """The simulated driver on a real bus, in real time, from ``seed``'s box and start, for ``duration`` s or
    until its unsafe state (then it publishes nothing more, as drake-iiwa-driver exits); returns the plant's
    truth (stage, peak contact force) and the stop."""
    driver = build_sim_driver(scenario, lcm)
    simulator, root = _realtime(driver.diagram, lcm)
    generator = RandomGenerator(seed)
    context = driver.diagram.GetMyMutableContextFromRoot(root)
    driver.diagram.SetRandomContext(context, generator)
    driver.sample_initial_state(root, generator)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    return {
        "stage": Stage(int(driver.diagram.GetOutputPort("task.stage").Eval(context)[0])).name.lower(),
        "stop": stop_reason(driver.diagram.GetOutputPort("task.protective_stop").Eval(context)),
        "peak_contact_force": round(float(driver.diagram.GetOutputPort("task.peak_contact_force").Eval(context)[0]), 1),
        "time": context.get_time(),
    }
