"""OSC in free space: forward dynamics realise the commanded task acceleration."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from vt_drake.systems.operational_space_controller import OperationalSpaceController

EFFORT = np.array([320, 320, 176, 176, 110, 40, 40], dtype=float)  # iiwa14.md, N·m


@pytest.fixture(scope="module")
def rig(station):
    plant = station.controller_plant
    frame_E = station.controller_arm.frame_E
    osc = OperationalSpaceController(plant, frame_E, 0.005, station.scenario.robot.q_nominal, 10.0, 2.0)
    return plant, frame_E, osc


def torque(osc, q, v, a_u):
    context = osc.CreateDefaultContext()
    osc.GetInputPort("joint_state").FixValue(context, np.concatenate([q, v]))
    osc.GetInputPort("acceleration").FixValue(context, a_u)
    osc.GetInputPort("blocked").FixValue(context, np.zeros(6))
    return osc.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()


def forward_dynamics(plant, q, v, tau):
    """v̇ from Drake's own forward dynamics (articulated-body), torque applied, no contact."""
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
    plant.get_actuation_input_port().FixValue(context, tau)
    return plant.EvalTimeDerivatives(context).get_generalized_velocity().CopyToVector()


def task_acceleration(plant, frame_E, q, v, vdot):
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, np.concatenate([q, v]))
    world = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame_E, np.zeros(3), world, world)
    Jdot_v = plant.CalcBiasSpatialAcceleration(context, JacobianWrtVariable.kV, frame_E, np.zeros(3), world, world)
    return J @ vdot + Jdot_v.get_coeffs()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_realised_task_acceleration_equals_the_command(rig, station, seed):
    plant, frame_E, osc = rig
    rng = np.random.default_rng(seed)
    q = np.asarray(station.scenario.robot.q_nominal) + rng.uniform(-0.3, 0.3, 7)
    v = rng.uniform(-0.3, 0.3, 7)
    a_u = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3)])  # [α; a]
    tau = torque(osc, q, v, a_u)
    assert np.all(np.abs(tau) < 0.99 * EFFORT)  # not saturated: the law holds exactly
    vdot = forward_dynamics(plant, q, v, tau)
    np.testing.assert_allclose(task_acceleration(plant, frame_E, q, v, vdot), a_u, atol=1e-8)


def test_nullspace_term_causes_no_task_acceleration(rig, station):
    plant, frame_E, osc = rig
    q = np.asarray(station.scenario.robot.q_nominal) + np.array([0.4, -0.2, 0.5, 0.3, -0.4, 0.2, 0.6])
    v = np.array([0.1, -0.2, 0.3, 0.0, 0.1, -0.1, 0.2])
    a_u = np.zeros(6)
    context = osc.CreateDefaultContext()
    osc.GetInputPort("joint_state").FixValue(context, np.concatenate([q, v]))
    osc.GetInputPort("acceleration").FixValue(context, a_u)
    osc.GetInputPort("blocked").FixValue(context, np.zeros(6))
    delta_tau = osc.compute(context, nullspace=True)[0] - osc.compute(context, nullspace=False)[0]
    assert np.linalg.norm(delta_tau) > 1.0  # the posture term is active...
    # Forward dynamics are affine in τ: this difference is M⁻¹ Δτ.
    delta_vdot = forward_dynamics(plant, q, v, delta_tau) - forward_dynamics(plant, q, v, np.zeros(7))
    assert np.linalg.norm(delta_vdot) > 0.1  # ...it moves the joints...
    world = plant.world_frame()
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame_E, np.zeros(3), world, world)
    np.testing.assert_allclose(J @ delta_vdot, 0.0, atol=1e-9)  # ...but not the end effector


def test_a_saturated_command_keeps_its_direction(rig, station):
    """Too large a task acceleration: the task torque is scaled as a whole until one joint is at its
    limit, so the joints' torques above gravity keep their ratios (no per-joint clipping)."""
    plant, frame_E, osc = rig
    q = np.asarray(station.scenario.robot.q_nominal)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    gravity = -plant.CalcGravityGeneralizedForces(context)
    a_u = np.array([0.1, -0.2, 0.05, 1.0, -0.5, 2.0])
    small = torque(osc, q, np.zeros(7), a_u) - gravity
    big = torque(osc, q, np.zeros(7), 1e3 * a_u) - gravity
    tau = big + gravity
    assert np.all(np.abs(tau) <= EFFORT + 1e-9)
    assert np.isclose(np.max(np.abs(tau) / EFFORT), 1.0)  # one joint at its limit, none beyond
    cosine = small @ big / np.linalg.norm(small) / np.linalg.norm(big)
    assert cosine == pytest.approx(1.0, abs=1e-9)
    osc_context = osc.CreateDefaultContext()
    osc.GetInputPort("joint_state").FixValue(osc_context, np.concatenate([q, np.zeros(7)]))
    osc.GetInputPort("acceleration").FixValue(osc_context, 1e3 * a_u)
    osc.GetInputPort("blocked").FixValue(osc_context, np.zeros(6))
    _, saturation = osc.compute(osc_context)
    scale = np.linalg.norm(big) / (1e3 * np.linalg.norm(small))
    assert saturation == pytest.approx(1.0 - scale, rel=1e-6) and saturation > 0.9


def test_a_blocked_axis_gets_its_force_through_the_diagonal_of_lambda(rig, station):
    """A push along z held by contact: the task force is diag(Λ) a_b, purely along z; the paper's
    law (decoupled_feedback=False) would push sideways too, through Λ_xz."""
    plant, frame_E, osc = rig
    q = np.asarray(station.scenario.robot.q_nominal)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    world = plant.world_frame()
    J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV, frame_E, np.zeros(3), world, world)
    Lambda = np.linalg.inv(J @ np.linalg.solve(plant.CalcMassMatrix(context), J.T))
    gravity = -plant.CalcGravityGeneralizedForces(context)
    a_b = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -2.0])
    paper = OperationalSpaceController(plant, frame_E, 0.005, q, 10.0, 2.0, decoupled_feedback=False)
    for system, expected in [(osc, np.diag(Lambda) * a_b), (paper, Lambda @ a_b)]:
        osc_context = system.CreateDefaultContext()
        system.GetInputPort("joint_state").FixValue(osc_context, np.concatenate([q, np.zeros(7)]))
        system.GetInputPort("acceleration").FixValue(osc_context, a_b)
        system.GetInputPort("blocked").FixValue(osc_context, a_b)
        tau, _ = system.compute(osc_context)
        F = np.linalg.lstsq(J.T, tau - gravity, rcond=None)[0]
        np.testing.assert_allclose(F, expected, atol=1e-8)
    assert abs(Lambda[3, 5]) > 1.0  # the coupling the decoupled law removes is real here
