"""F/T sensor (PlantMonitor): closed form and 1 kHz window on fixed inputs; free space and pressing in the station."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ContactResults
from pydrake.systems.analysis import Simulator

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.policies import make_constant_policy
from vt_drake.probes import fixed_scenario
from vt_drake.scenario import SafetyConfig
from vt_drake.systems.episode_statistics import peg_contact_force
from vt_drake.systems.plant_monitor import PlantMonitor


def test_window_is_oldest_first_and_updates_at_1khz(station):
    plant, weld = station.plant, station.arm.weld
    peg = weld.child_body()
    sensor = PlantMonitor(plant, weld, 0.001, 32, plant.GetCollisionGeometriesForBody(peg), 0.001, 0.005, 0.05)
    simulator = Simulator(sensor)
    context = simulator.get_mutable_context()
    plant_context = plant.CreateDefaultContext()
    poses = plant.get_body_poses_output_port().Eval(plant_context)
    sensor.GetInputPort("body_poses").FixValue(context, poses)
    sensor.GetInputPort("contact_results").FixValue(context, ContactResults())
    for name in ("external_torque", "contact_torque"):
        sensor.GetInputPort(name).FixValue(context, np.zeros(7))
    sensor.GetInputPort("saturation").FixValue(context, [0.0])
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
    assert sensor.GetOutputPort("peak_contact_force").Eval(context)[0] == 0.0  # nothing touched


def hold_scenario(scenario, offset_x):
    """Box fixed at (0.6, 0); the tip starts 5 mm above the rim, ``offset_x`` from the hole's centre."""
    return fixed_scenario(scenario, [0.6 + offset_x, 0.0, scenario.box.top + 0.005])


def test_free_space_reads_zero(scenario):
    loop = build_closed_loop(hold_scenario(scenario, 0.03), make_constant_policy([0.0, 0.0, 0.0]))
    result = run_episode(loop, seed=0, duration=0.5)
    wrench = result.station_output(loop, "ft.wrench")
    assert np.linalg.norm(wrench[:3]) < 0.05  # N
    assert np.linalg.norm(wrench[3:]) < 0.005  # N·m
    assert result.station_output(loop, "task.stage")[0] == 0  # never touched
    assert result.station_output(loop, "task.contact")[0] == 0


def test_pressing_on_the_box_reads_the_plants_contact_force_and_the_commanded_press(scenario):
    """At the default friction. The reading equals the plant's contact force on the peg (in S), and
    its normal part the OSC's press along the blocked z axis, Λ_zz a_b,z (OperationalSpaceController).
    The paper's task: the full-speed landing from 5 mm would trip the protective stop."""
    unstopped = dataclasses.replace(hold_scenario(scenario, 0.03), safety=SafetyConfig(enabled=False))
    loop = build_closed_loop(unstopped, make_constant_policy([0.0, 0.0, -0.01]))
    result = run_episode(loop, seed=0, duration=2.0)
    station = loop.diagram.GetSubsystemByName("station")
    station_context = station.GetMyContextFromRoot(result.context)
    osc = station.GetSubsystemByName("operational_space_controller")
    M, J, Jdot_v, _, _ = osc.terms(osc.GetMyContextFromRoot(result.context))
    Lambda = np.linalg.inv(J @ np.linalg.solve(M, J.T))
    impedance = station.GetSubsystemByName("cartesian_impedance")
    a_b = impedance.GetOutputPort("blocked").Eval(impedance.GetMyContextFromRoot(result.context))
    a_u = station.GetOutputPort("control.acceleration").Eval(station_context)
    assert a_b[5] < 0  # z is held by the box: its press is a saturated spring
    commanded_z = (Lambda @ (a_u - a_b - Jdot_v) + np.diag(Lambda) * a_b)[5]  # N, W: the OSC's task force
    pose = station.GetOutputPort("robot.ee_pose").Eval(station_context)
    R_WS = RotationMatrix(Quaternion(pose[3:]))  # S and E share orientation
    results = station.GetOutputPort("plant.contact_results").Eval(station_context)
    peg = loop.station.arm.peg_body
    on_peg_W = peg_contact_force(
        results, frozenset(loop.station.plant.GetCollisionGeometriesForBody(peg)), int(peg.index())
    )
    measured_S = station.GetOutputPort("ft.wrench").Eval(station_context)[:3]
    np.testing.assert_allclose(measured_S, R_WS.inverse() @ on_peg_W, atol=0.02 * np.linalg.norm(on_peg_W))
    assert on_peg_W[2] == pytest.approx(-commanded_z, rel=0.05)  # the box pushes back what the OSC presses
    assert measured_S[2] < -10.0  # the tip is pushed back along -z of S
    assert station.GetOutputPort("task.stage").Eval(station_context)[0] == 1  # touched
    assert station.GetOutputPort("task.contact").Eval(station_context)[0] == 1
