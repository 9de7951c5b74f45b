"""Real-time factors of the station, measured in one run on one pinned core.

  python benchmarks/bench_station.py [--scenario square] [--seconds 5]

The like-for-like rows (the target's): the full closed loop is run once and
its torque command logged; the bare plant then replays those torques from the
same initial state, and follows the loop's trajectory bit for bit (the script
checks the final state), so the replay rows simulate exactly the loop's
contacts and differ from it only by what the station adds:

1. the full closed loop: station (interpolator, impedance, OSC at 200 Hz, the
   plant monitor's F/T and episode statistics at 1 kHz, reward) + heuristic policy at 20 Hz,
   with a 20 Hz hold on camera.rgb so the camera renders as it does when
   recorded or read by a learned policy (a heuristic episode: reach, insert, hold);
2. the plant replaying (1)'s torques; 3. the same + the RGB camera at 20 Hz
   (a zero-order hold samples it): the floor the target names;
4. (3) + the plant monitor (the F/T sensor and the episode statistics, one
   Python update at 1 kHz): what the station's 1 kHz sensing costs, with the
   plant's work it asks for;
5. (3) + what the station asks of the plant at 1 kHz, evaluated in C++ (zero-order
   holds on the reaction forces, contact results, body poses and generalized
   contact forces) and one empty Python update at 1 kHz: the floor of any station
   whose 1 kHz sensing is Python.

Then the older rows: the bare plant and plant + camera holding a snapshot (the
peg pressed at the bottom of the hole, 4 s into a heuristic episode: one
contact state for all 5 s, not the loop's), (1) with depth and label images
also consumed at 20 Hz (unconsumed, they are never rendered), (1) with Drake's
default sampled plant output ports (our default plant config turns them off:
vt_drake/scenario.py), and the snapshot plant with one empty Python periodic
update at 1 kHz (what the simulator's call into a Python event costs).
Prints each RTF (simulated s / wall s), median and best of ``--repeats``
rounds (this VM's timings vary by ±15 %), the ratios the targets name, and the
per-frame render costs the rows imply. Then one more run of (1) with a timer
on every call the simulator makes into our Python systems: where the loop's
time goes, per system (each including what its callbacks evaluate, the plant's
work included), the rest being the plant's steps and the simulator (C++).
"""

import argparse
import collections
import contextlib
import copy
import dataclasses
import functools
import importlib
import inspect
import os
import pkgutil
import statistics
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, LogVectorOutput, TrajectorySource, ZeroOrderHold
from pydrake.trajectories import PiecewisePolynomial

import vt_drake.policies
import vt_drake.systems
from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.scenario import load_scenario
from vt_drake.station import add_camera, add_plant_monitor, add_world


def hold(builder, port, period):
    """A zero-order hold on an abstract port: evaluates it every period (on an image port, renders it)."""
    zoh = builder.AddSystem(ZeroOrderHold(period, AbstractValue.Make(port.Allocate().get_value())))
    builder.Connect(port, zoh.get_input_port())


class EmptyUpdate(LeafSystem):
    """A periodic discrete update whose Python callback does nothing."""

    def __init__(self, period):
        super().__init__()
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, lambda context, state: EventStatus.Succeeded())


@contextlib.contextmanager
def callback_timers():
    """Wall time of every call the simulator makes into our LeafSystems' methods, summed per class.

    A call made while another is running (an input evaluated inside a callback)
    counts towards the outer one. The classes are restored on exit.
    """
    totals, depth, patched = collections.Counter(), [0], []

    def timed(name, method):
        @functools.wraps(method)
        def call(*args, **kwargs):
            if depth[0]:
                return method(*args, **kwargs)
            depth[0] += 1
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                totals[name] += time.perf_counter() - start
                depth[0] -= 1

        return call

    for package in (vt_drake.systems, vt_drake.policies):
        for info in pkgutil.iter_modules(package.__path__, package.__name__ + "."):
            module = importlib.import_module(info.name)
            for cls in vars(module).values():
                if inspect.isclass(cls) and issubclass(cls, LeafSystem) and cls.__module__ == module.__name__:
                    for name, method in list(vars(cls).items()):
                        if inspect.isfunction(method) and name.startswith("_") and not name.startswith("__"):
                            patched.append((cls, name, method))
                            setattr(cls, name, timed(cls.__name__, method))
    try:
        yield totals
    finally:
        for cls, name, method in patched:
            setattr(cls, name, method)


def contact_snapshot(scenario, seed):
    """Plant positions/velocities, box pose and OSC torque 4 s into a heuristic episode (peg at the bottom)."""
    loop = build_closed_loop(scenario, "heuristic")
    result = run_episode(loop, seed, 4.0, stop_on_completion=False)
    plant = loop.station.plant
    plant_context = plant.GetMyContextFromRoot(result.context)
    torque = result.station_output(loop, "control.torque")
    joint = loop.station.box.joint
    box_pose = (joint.get_translation(plant_context), joint.get_rotation(plant_context))
    contact_results = result.station_output(loop, "plant.contact_results")
    inspector = loop.station.diagram.GetSubsystemByName("scene_graph").model_inspector()
    contacts = []  # (rigid geometry name, polygons) per hydroelastic contact surface
    for i in range(contact_results.num_hydroelastic_contacts()):
        surface = contact_results.hydroelastic_contact_info(i).contact_surface()
        names = [inspector.GetName(g) for g in (surface.id_M(), surface.id_N())]
        contacts.append((next(n for n in names if not n.startswith("ft_sensor")), surface.num_faces()))
    return plant.GetPositionsAndVelocities(plant_context), box_pose, torque, result.stage, contacts


def time_world(scenario, snapshot, seconds, camera: bool, python_event: bool = False):
    x, (p_box, yaw), torque, _, _ = snapshot
    builder = DiagramBuilder()
    world = add_world(builder, scenario)
    plant, arm = world.plant, world.arm
    q_arm = plant.GetPositionsFromArray(arm.instance, x[: plant.num_positions()])
    pid = builder.AddSystem(PidController(np.full(7, 2000.0), np.zeros(7), np.full(7, 50.0)))
    adder = builder.AddSystem(Adder(2, 7))
    desired = builder.AddSystem(ConstantVectorSource(np.concatenate([q_arm, np.zeros(7)])))
    feedforward = builder.AddSystem(ConstantVectorSource(torque))
    builder.Connect(plant.get_state_output_port(arm.instance), pid.get_input_port_estimated_state())
    builder.Connect(desired.get_output_port(), pid.get_input_port_desired_state())
    builder.Connect(pid.get_output_port(), adder.get_input_port(0))
    builder.Connect(feedforward.get_output_port(), adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), plant.get_actuation_input_port(arm.instance))
    if camera:
        _, rgb = add_camera(builder, world, scenario.camera)
        hold(builder, rgb.get_output_port(), scenario.control.policy_period)
    if python_event:
        builder.AddSystem(EmptyUpdate(scenario.ft.period))
    return seconds / run_world(builder, world, x, (p_box, yaw), seconds)[0]


def run_world(builder, world, x, box_pose, seconds):
    """(wall s, final plant state) of ``seconds`` simulated from plant state ``x``, the box at ``box_pose``."""
    simulator = Simulator(builder.Build())
    plant_context = world.plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    world.plant.SetPositionsAndVelocities(plant_context, x)
    world.box.joint.set_pose(plant_context, *box_pose)
    world.box.joint.Lock(plant_context)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(seconds)
    return time.perf_counter() - start, world.plant.GetPositionsAndVelocities(plant_context)


def loop_torques(scenario, seed, seconds):
    """The closed loop's run of ``time_closed_loop``, its torque command logged: (initial plant state, box
    pose, ZOH trajectory of the torque as the plant reads it, final plant state). The OSC updates its torque
    every control period; the plant's step at the same instant reads the torque held before that update
    (every discrete update at an instant reads the same state), so the logged torque of the update at t
    acts on the plant's steps after t, t + the plant step included."""
    loop = build_closed_loop(scenario, "heuristic")
    builder = DiagramBuilder()
    builder.AddNamedSystem("closed_loop", loop.diagram)
    hold(builder, loop.diagram.GetOutputPort("camera.rgb"), scenario.control.policy_period)
    step, period = scenario.plant_config.time_step, scenario.control.control_period
    log = LogVectorOutput(loop.diagram.GetOutputPort("control.torque"), builder, step)
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    loop.reset(context, seed)
    simulator.Initialize()
    plant, joint = loop.station.plant, loop.station.box.joint
    plant_context = plant.GetMyContextFromRoot(context)
    x0 = plant.GetPositionsAndVelocities(plant_context)
    box_pose = (joint.get_translation(plant_context), joint.get_rotation(plant_context))
    simulator.AdvanceTo(seconds)
    data = log.FindLog(context)
    every = round(period / step)  # a sample taken one step after each update holds that update's torque
    times, torques = data.sample_times()[1::every] - step, data.data()[:, 1::every]
    breaks = np.append(times, times[-1] + period) + step
    torque = PiecewisePolynomial.ZeroOrderHold(breaks, np.hstack([torques, torques[:, -1:]]))
    return x0, box_pose, torque, plant.GetPositionsAndVelocities(plant_context)


def time_replay(scenario, replay, seconds, camera=True, monitor=False, floor=False):
    """(RTF, |final state − the loop's| max) of the plant replaying the loop's torques (``loop_torques``),
    with the RGB camera at 20 Hz, with ``monitor`` the station's ``PlantMonitor`` (F/T and statistics),
    and with ``floor`` the plant's 1 kHz outputs the station reads held in C++ plus one empty Python
    update at 1 kHz (the module docstring)."""
    x0, box_pose, torque, x_final = replay
    builder = DiagramBuilder()
    world = add_world(builder, scenario)
    plant = world.plant
    source = builder.AddSystem(TrajectorySource(torque))
    builder.Connect(source.get_output_port(), plant.get_actuation_input_port(world.arm.instance))
    if camera:
        _, rgb = add_camera(builder, world, scenario.camera)
        hold(builder, rgb.get_output_port(), scenario.control.policy_period)
    if monitor:
        saturation = builder.AddSystem(ConstantVectorSource([0.0])).get_output_port()
        add_plant_monitor(builder, world, scenario, saturation)
    if floor:
        step = scenario.plant_config.time_step
        for port in (
            plant.get_reaction_forces_output_port(),
            plant.get_contact_results_output_port(),
            plant.get_body_poses_output_port(),
        ):
            hold(builder, port, step)
        zoh = builder.AddSystem(ZeroOrderHold(step, plant.num_velocities(world.arm.instance)))
        builder.Connect(plant.get_generalized_contact_forces_output_port(world.arm.instance), zoh.get_input_port())
        builder.AddSystem(EmptyUpdate(step))
    wall, x = run_world(builder, world, x0, box_pose, seconds)
    return seconds / wall, float(np.abs(x - x_final).max())


def time_rgb_alone(scenario, snapshot, frames=100):
    """Wall ms per RGB frame rendered in a loop at the snapshot (joint 1 nudged so each frame renders)."""
    builder = DiagramBuilder()
    world = add_world(builder, scenario)
    _, rgb = add_camera(builder, world, scenario.camera)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = world.plant.GetMyMutableContextFromRoot(context)
    q = snapshot[0][: world.plant.num_positions()].copy()
    port, rgb_context = rgb.get_output_port(), rgb.GetMyContextFromRoot(context)
    port.Eval(rgb_context)
    start = time.perf_counter()
    for _ in range(frames):
        q[0] += 1e-6
        world.plant.SetPositions(plant_context, q)
        port.Eval(rgb_context)
    return (time.perf_counter() - start) / frames * 1e3


def time_closed_loop(scenario, seed, seconds, consume=("camera.rgb",)):
    loop = build_closed_loop(scenario, "heuristic")
    builder = DiagramBuilder()
    builder.AddNamedSystem("closed_loop", loop.diagram)
    for name in consume:
        hold(builder, loop.diagram.GetOutputPort(name), scenario.control.policy_period)
    simulator = Simulator(builder.Build())
    loop.reset(simulator.get_mutable_context(), seed)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(seconds)
    return seconds / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per measurement")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=3, help="runs per row; medians are reported")
    parser.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    args = parser.parse_args()
    if not args.all_cores:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    scenario = load_scenario(args.scenario)
    sampled_config = copy.copy(scenario.plant_config)
    sampled_config.use_sampled_output_ports = True
    sampled = dataclasses.replace(scenario, plant_config=sampled_config)
    print(f"scenario {args.scenario}, {args.seconds:g} s simulated per row, cores {sorted(os.sched_getaffinity(0))}")
    snapshot = contact_snapshot(scenario, args.seed)
    replay = loop_torques(scenario, args.seed, args.seconds)
    differences = []

    def replayed(**kwargs):
        rtf, difference = time_replay(scenario, replay, args.seconds, **kwargs)
        differences.append(difference)
        return rtf

    measurements = {
        "full closed loop (RGB)": lambda: time_closed_loop(scenario, args.seed, args.seconds),
        "replay: plant": lambda: replayed(camera=False),
        "replay: plant + camera (RGB, 20 Hz)": lambda: replayed(),
        "replay: + plant monitor (F/T, statistics)": lambda: replayed(monitor=True),
        "replay: + 1 kHz outputs in C++": lambda: replayed(floor=True),
        "snapshot: bare plant with contact": lambda: time_world(scenario, snapshot, args.seconds, camera=False),
        "snapshot: plant + camera (RGB, 20 Hz)": lambda: time_world(scenario, snapshot, args.seconds, camera=True),
        "full closed loop + depth + label": lambda: time_closed_loop(
            scenario, args.seed, args.seconds, consume=("camera.rgb", "camera.depth", "camera.label")
        ),
        "full closed loop, sampled plant ports": lambda: time_closed_loop(sampled, args.seed, args.seconds),
        "snapshot: + empty Python 1 kHz update": lambda: time_world(
            scenario, snapshot, args.seconds, camera=False, python_event=True
        ),
    }
    # Rounds over all rows, so that drift in the machine's speed affects every row alike.
    runs = {name: [] for name in measurements}
    for _ in range(args.repeats):
        for name, measure in measurements.items():
            runs[name].append(measure())
    surfaces = ", ".join(f"{name} {faces} polygons" for name, faces in snapshot[4])
    print(f"(snapshot: {snapshot[3].name.lower()} insertion; peg contact surfaces: {surfaces})")
    print(f"{'':40s} {'median':>7s} {'best':>7s}   all {args.repeats} runs")
    median = {name: statistics.median(r) for name, r in runs.items()}
    for name, r in runs.items():
        print(f"{name:40s} {median[name]:7.2f} {max(r):7.2f}   " + " ".join(f"{x:.2f}" for x in r))
    print(f"replays: final plant state within {max(differences):.1e} of the loop's (bit for bit: 0)")
    full, camera = median["full closed loop (RGB)"], median["replay: plant + camera (RGB, 20 Hz)"]
    print(f"full loop cost / replayed plant+camera cost (medians): {camera / full:.2f} (target <= 1.6)")
    for row in ("replay: + plant monitor (F/T, statistics)", "replay: + 1 kHz outputs in C++"):
        print(f"  {row[8:]}: {1 / median[row] - 1 / camera:+.3f} wall s per simulated s")
    floor = median["replay: + 1 kHz outputs in C++"]
    print(f"  a station with Python at 1 kHz cannot cost less than x{camera / floor:.2f} the replay + camera")
    snapshot_camera = median["snapshot: plant + camera (RGB, 20 Hz)"]
    print(f"full loop cost / snapshot plant+camera cost (not like for like): {snapshot_camera / full:.2f}")
    print(f"full loop real-time factor (median): {full:.2f} (target >= 2)")
    depth_label = median["full closed loop + depth + label"]
    print(f"depth + label, when consumed: x{full / depth_label:.2f} the loop's cost (unconsumed: never rendered)")
    frames = 1 / scenario.control.policy_period  # camera frames per simulated s
    rgb_ms = (1 / camera - 1 / median["replay: plant"]) / frames * 1e3
    depth_label_ms = (1 / depth_label - 1 / full) / frames * 1e3
    print(f"per frame: RGB {rgb_ms:.1f} ms, depth + label {depth_label_ms:.1f} ms (wall, inside the simulation)")
    print(f"RGB frames rendered back to back, outside a simulation: {time_rgb_alone(scenario, snapshot):.1f} ms")
    sampled_cost = full / median["full closed loop, sampled plant ports"]
    print(f"sampled plant output ports: x{sampled_cost:.2f} the loop's cost")
    event_s = 1 / median["snapshot: + empty Python 1 kHz update"] - 1 / median["snapshot: bare plant with contact"]
    print(f"an empty Python update event: {event_s * scenario.ft.period * 1e6:.0f} us a call")

    with callback_timers() as totals:
        rtf = time_closed_loop(scenario, args.seed, args.seconds)
    loop_s = 1 / rtf
    print(f"\nwhere the full loop's time goes (one timed run, RTF {rtf:.2f}), wall s per simulated s:")
    for name, seconds in totals.most_common():
        print(f"  {name:34s} {seconds / args.seconds:6.3f}")
    rest = loop_s - sum(totals.values()) / args.seconds
    print(f"  {'plant steps and simulator (C++)':34s} {rest:6.3f}")
    render = totals["RgbImage"] / args.seconds
    print(f"with every other Python system free, plant steps + RGB render alone: RTF {1 / (rest + render):.2f}")


if __name__ == "__main__":
    main()
