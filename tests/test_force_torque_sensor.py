"""F/T sensor: closed form and 1 kHz window on fixed inputs; free space and pressing in the station."""

import dataclasses

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.schema import UniformVector
from pydrake.math import RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.systems.analysis import Simulator

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.policies import make_constant_policy
from vt_drake.systems.force_torque_sensor import ForceTorqueSensor


def test_window_is_oldest_first_and_updates_at_1khz(station):
    plant, weld = station.plant, station.arm.weld
    sensor = ForceTorqueSensor(plant, weld, 0.001, 32)
    simulator = Simulator(sensor)
    context = simulator.get_mutable_context()
    plant_context = plant.CreateDefaultContext()
    poses = plant.get_body_poses_output_port().Eval(plant_context)
    sensor.GetInputPort("body_poses").FixValue(context, poses)
    peg = weld.child_body()
    R_WS = poses[int(peg.index())].rotation()
    m, p_com = peg.default_spatial_inertia().get_mass(), peg.default_spatial_inertia().get_com()
    weight_S = R_WS.inverse() @ (m * np.array([0, 0, -9.81]))
    reactions = [SpatialForce(np.zeros(3), np.zeros(3)) for _ in range(plant.num_joints())]
    for k in range(40):
        reactions[int(weld.index())] = SpatialForce(tau=[0.0, 0.0, 0.5 * k], f=[k, 0.0, 0.0])
        sensor.GetInputPort("reaction_forces").FixValue(context, reactions)
        simulator.AdvanceTo(k * 0.001 + 0.0005)  # the update at k ms reads sample k
    window = sensor.GetOutputPort("window").Eval(context).reshape(32, 6)
    expected_weight = np.concatenate([weight_S, np.cross(p_com, weight_S)])
    for row, k in zip(window, range(8, 40), strict=True):
        np.testing.assert_allclose(row, [-k, 0, 0, 0, 0, -0.5 * k] - expected_weight, atol=1e-9)
    np.testing.assert_allclose(sensor.GetOutputPort("wrench").Eval(context), window[-1])


def hold_scenario(scenario, offset_x, friction=None):
    """Box fixed at (0.6, 0); the tip starts 5 mm above the rim, ``offset_x`` from the hole's centre.

    ``friction`` (both peg and box) lets a test hold the peg still while it presses: the OSC's
    force F = Λ a_u has lateral components once contact stops the motion it was meant to cause.
    """
    top = scenario.box.hole_depth + scenario.box.bottom_thickness
    start = [0.6 + offset_x, 0.0, top + 0.005]
    mu = {} if friction is None else {"friction": friction}
    return dataclasses.replace(
        scenario,
        peg=dataclasses.replace(scenario.peg, **mu),
        box=dataclasses.replace(scenario.box, position=UniformVector[2](min=[0.6, 0.0], max=[0.6, 0.0]), **mu),
        robot=dataclasses.replace(scenario.robot, initial_ee_position=UniformVector[3](min=start, max=start)),
    )


def test_free_space_reads_zero(scenario):
    loop = build_closed_loop(hold_scenario(scenario, 0.03), make_constant_policy([0.0, 0.0, 0.0]))
    result = run_episode(loop, seed=0, duration=0.5)
    wrench = result.station_output(loop, "ft.wrench")
    assert np.linalg.norm(wrench[:3]) < 0.05  # N
    assert np.linalg.norm(wrench[3:]) < 0.005  # N·m
    assert result.station_output(loop, "task.stage")[0] == 0  # never touched
    assert result.station_output(loop, "task.contact")[0] == 0


def test_pressing_on_the_box_reads_the_commanded_force(scenario):
    loop = build_closed_loop(hold_scenario(scenario, 0.03, friction=1.0), make_constant_policy([0.0, 0.0, -0.01]))
    result = run_episode(loop, seed=0, duration=2.0)
    station = loop.diagram.GetSubsystemByName("station")
    station_context = station.GetMyContextFromRoot(result.context)
    osc = station.GetSubsystemByName("operational_space_controller")
    osc_context = osc.GetMyContextFromRoot(result.context)
    M, J, Jdot_v, _, _ = osc.terms(osc_context)
    Lambda = np.linalg.inv(J @ np.linalg.solve(M, J.T))
    a_u = station.GetOutputPort("control.acceleration").Eval(station_context)
    commanded_W = (Lambda @ (a_u - Jdot_v))[3:]  # the task force the OSC applies at the tip, in W
    assert commanded_W[2] < -20.0  # it does press down (≈ Λ k_p · 1 cm)
    pose = station.GetOutputPort("robot.ee_pose").Eval(station_context)
    R_WS = RotationMatrix(Quaternion(pose[3:]))  # S and E share orientation
    expected_S = R_WS.inverse() @ (-commanded_W)  # the box pushes back with the opposite force
    measured_S = station.GetOutputPort("ft.wrench").Eval(station_context)[:3]
    np.testing.assert_allclose(measured_S, expected_S, atol=0.02 * np.linalg.norm(expected_S))
    assert measured_S[2] < -20.0  # the tip is pushed back along -z of S
    assert station.GetOutputPort("task.stage").Eval(station_context)[0] == 1  # touched
    assert station.GetOutputPort("task.contact").Eval(station_context)[0] == 1
