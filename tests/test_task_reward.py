"""Staged reward at and between stage boundaries; the stage never goes backwards."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import ContactResults

from vt_drake.scenario import RewardConfig
from vt_drake.station import R_HE_INSERTED
from vt_drake.systems.task_reward import (
    Stage,
    TaskReward,
    landing_penalty,
    normalized_return,
    stage_of,
    staged_reward,
)

C = RewardConfig()
H_D = 0.03


def test_completion_and_insertion():
    assert staged_reward([0, 0, -H_D], H_D, C) == 10.0
    assert staged_reward([0, 0, -(H_D - C.eps_bottom)], H_D, C) == 10.0  # at ε₂ from the bottom
    just_above = staged_reward([0, 0, -(H_D - C.eps_bottom) + 1e-6], H_D, C)
    assert just_above == pytest.approx(6.0, abs=1e-3)  # insertion's top value, below completion
    assert staged_reward([0, 0, -1e-9], H_D, C) == pytest.approx(4.0)  # just inside the rim
    mid = -(H_D - C.eps_bottom) / 2
    assert staged_reward([0.001, 0, mid], H_D, C) == pytest.approx(5.0)


def test_alignment_and_reaching():
    assert staged_reward([0, 0, 0.05], H_D, C) == 2.0
    assert staged_reward([C.eps_align, 0, 0.05], H_D, C) == pytest.approx(2 - C.c_a * C.eps_align)
    outside = [C.eps_align + 1e-9, 0, 0.05]
    expected = C.c_r - C.c_r / 2 * (np.tanh(C.lam * np.linalg.norm(outside)) + np.tanh(C.lam * C.eps_align))
    assert staged_reward(outside, H_D, C) == pytest.approx(expected)
    assert staged_reward([1.0, 1.0, 1.0], H_D, C) < 0.01  # far away: nearly nothing


def test_stage_ranges_are_ordered():
    rng = np.random.default_rng(0)
    reach = [
        staged_reward(p, H_D, C)
        for p in rng.uniform([-0.3, -0.3, -0.1], [0.3, 0.3, 0.3], (2000, 3))
        if np.hypot(p[0], p[1]) > C.eps_align
    ]
    align = [staged_reward([r, 0, z], H_D, C) for r, z in rng.uniform([0, 0], [C.eps_align, 0.2], (500, 2))]
    insert = [staged_reward([0, 0, -z], H_D, C) for z in rng.uniform(1e-6, H_D - C.eps_bottom - 1e-6, 500)]
    assert max(reach) <= C.c_r < min(align) <= max(align) < min(insert) <= max(insert) < C.completion


def test_height_shaped_alignment():
    import dataclasses

    shaped = dataclasses.replace(C, height_gain=10.0)
    for p in ([0, 0, -0.01], [0, 0, 0.0], [0.003, 0, -0.02], [0.02, 0, 0.05]):  # only alignment changes
        assert staged_reward(p, H_D, shaped) == staged_reward(p, H_D, C)
    heights = np.linspace(0, 0.2, 50)
    aligned = [staged_reward([0.004, 0, z], H_D, shaped) for z in heights]
    assert aligned[0] == pytest.approx(2 - C.c_a * 0.004)
    expected = [2 - C.c_a * 0.004 - np.tanh(10 * z) for z in heights]
    np.testing.assert_allclose(aligned, expected)
    assert np.all(np.diff(aligned) < 0)  # descending pays
    # At the largest gain the scenario allows (lam) alignment still pays more than reaching next to it.
    rng = np.random.default_rng(1)
    for r, z in rng.uniform([0, 0], [C.eps_align, 0.3], (500, 2)):
        beside = staged_reward([C.eps_align + 1e-9, 0, z], H_D, shaped)
        assert staged_reward([r, 0, z], H_D, dataclasses.replace(C, height_gain=C.lam)) > beside


def test_normalized_return_is_the_papers():
    assert normalized_return(5000.0, 500, 500, True, 10.0) == 1.0
    # 20 steps to complete (reward 30 on the way), stopped there: the 480 steps left count at 10.
    assert normalized_return(30 + 10, 21, 500, True, 10.0) == pytest.approx((40 + 479 * 10) / 5000)
    assert normalized_return(400.0, 100, 500, False, 10.0) == pytest.approx(0.08)  # not completed: nothing added
    with pytest.raises(ValueError, match="horizon"):
        normalized_return(1.0, 1, 0, False, 10.0)


def test_beside_the_box_is_not_inserted():
    assert staged_reward([0.1, 0, -0.02], H_D, C) < C.c_r
    assert stage_of([0.1, 0, -0.02], False, H_D, C) == Stage.FAILED


def test_stage_boundaries():
    assert stage_of([0, 0, 0.01], False, H_D, C) == Stage.FAILED
    assert stage_of([0, 0, 0.0], True, H_D, C) == Stage.TOUCHED
    assert stage_of([0, 0, -C.insert_depth + 1e-6], True, H_D, C) == Stage.TOUCHED
    assert stage_of([0, 0, -C.insert_depth - 1e-6], False, H_D, C) == Stage.INSERTED
    assert stage_of([0, 0, -(H_D - C.eps_bottom)], True, H_D, C) == Stage.COMPLETED


def reward_rig(station, config=C, half_clearance=0.0):
    """(system, context, place): the TaskReward on fixed poses; ``place(X_HE)`` puts the peg tip there."""
    plant = station.plant
    system = TaskReward(
        plant,
        station.arm.frame_E,
        station.box.frame_H,
        [],
        [],
        H_D,
        config,
        station.scenario.control.control_period,
        R_HE_INSERTED,
        half_clearance,
    )
    context = system.CreateDefaultContext()
    plant_context = plant.CreateDefaultContext()
    poses = list(plant.get_body_poses_output_port().Eval(plant_context))
    X_WH = station.box.frame_H.CalcPoseInWorld(plant_context)
    X_PE = station.arm.frame_E.GetFixedPoseInBodyFrame()
    peg = int(station.arm.peg_body.index())
    system.GetInputPort("contact_results").FixValue(context, ContactResults())
    system.GetInputPort("contact_torque").FixValue(context, np.zeros(7))  # nothing touches the arm or the peg

    def place(X_HE):
        poses[peg] = X_WH @ X_HE @ X_PE.inverse()
        system.GetInputPort("body_poses").FixValue(context, poses)

    return system, context, place


def test_peg_in_hole_quaternion_is_continuous_through_pointing_down(station):
    """R_HE pointing down has w = 0, where Drake's w ≥ 0 convention flips sign; ours stays near +q_ref."""
    system, context, place = reward_rig(station)
    q_ref = R_HE_INSERTED.ToQuaternion().wxyz()
    for angle in (-0.05, -1e-6, 0.0, 1e-6, 0.05):
        for axis in (RotationMatrix.MakeXRotation, RotationMatrix.MakeYRotation, RotationMatrix.MakeZRotation):
            R_HE = axis(angle) @ R_HE_INSERTED
            place(RigidTransform(R_HE, [0.0, 0.0, 0.01]))
            q = system.GetOutputPort("peg_in_hole").Eval(context)[3:]
            assert q @ q_ref > 0.99, (angle, q)
            np.testing.assert_allclose(RotationMatrix(Quaternion(q)).matrix(), R_HE.matrix(), atol=1e-12)


def test_system_stage_never_goes_backwards(station):
    system, context, place = reward_rig(station)

    def step_at(s):
        place(RigidTransform(s))
        np.testing.assert_allclose(system.GetOutputPort("peg_in_hole").Eval(context)[:3], s, atol=1e-12)
        assert system.GetOutputPort("reward").Eval(context)[0] == pytest.approx(staged_reward(s, H_D, C))
        update = system.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(update)
        return Stage(int(system.GetOutputPort("stage").Eval(context)[0]))

    assert step_at([0.0, 0.0, 0.05]) == Stage.FAILED
    assert step_at([0.0, 0.0, -0.015]) == Stage.INSERTED
    assert step_at([0.0, 0.0, 0.05]) == Stage.INSERTED  # pulled out again: the stage stays
    assert step_at([0.0, 0.0, -0.029]) == Stage.COMPLETED
    assert step_at([0.2, 0.0, 0.2]) == Stage.COMPLETED


def test_landing_penalty_is_a_braking_funnel_and_a_force_hinge():
    """v_allowed = approach_speed + h / approach_time, h above the bottom over (or in) the hole, above the rim
    beside it; the force term is a hinge at force_threshold. Every term is 0 in the paper's reward."""
    gentle = RewardConfig(speed_penalty=50.0, force_penalty=0.2, force_threshold=10.0)
    half = 0.001  # half the 2 mm clearance
    assert landing_penalty([0, 0, 0.01], 0.2, 30.0, H_D, half, C) == 0.0  # the paper's reward: no terms
    # Over the hole, 1 cm above the rim: 4 cm above the bottom, allowed 0.01 + 0.04 / 0.25 = 0.17 m/s.
    assert landing_penalty([0, 0, 0.01], 0.2, 0.0, H_D, half, gentle) == pytest.approx(50 * 0.03)
    # 5 mm beside the centre the rim is below: 1 cm, allowed 0.05 m/s.
    assert landing_penalty([0.005, 0, 0.01], 0.2, 0.0, H_D, half, gentle) == pytest.approx(50 * 0.15)
    # Inside the hole (1 cm below the rim, even off-centre): 2 cm above the bottom, allowed 0.09 m/s.
    assert landing_penalty([0.003, 0, -0.01], 0.2, 0.0, H_D, half, gentle) == pytest.approx(50 * 0.11)
    # At the surface only approach_speed is allowed; rising or slower than allowed costs nothing.
    assert landing_penalty([0.005, 0, 0.0], 0.03, 0.0, H_D, half, gentle) == pytest.approx(50 * 0.02)
    assert landing_penalty([0.005, 0, 0.01], -0.2, 0.0, H_D, half, gentle) == 0.0
    assert landing_penalty([0.005, 0, 0.01], 0.04, 0.0, H_D, half, gentle) == 0.0
    # The force hinge: 0.2 per N above 10 N.
    assert landing_penalty([0.005, 0, 0.0], 0.0, 30.0, H_D, half, gentle) == pytest.approx(4.0)
    assert landing_penalty([0.005, 0, 0.0], 0.0, 9.0, H_D, half, gentle) == 0.0


def test_the_system_reward_subtracts_the_landing_terms(station):
    """TaskReward with the gentle terms: the staged reward less landing_penalty of the peg tip's velocity
    (the peg's spatial velocity shifted to its tip) and the step's force input."""
    from pydrake.multibody.math import SpatialVelocity

    gentle = RewardConfig(speed_penalty=50.0, force_penalty=0.2, force_threshold=10.0)
    system, context, place = reward_rig(station, gentle, 0.001)
    s = [0.005, 0.0, 0.01]
    place(RigidTransform(R_HE_INSERTED, s))
    peg = int(station.arm.peg_body.index())
    velocities = [SpatialVelocity(np.zeros(6)) for _ in range(station.plant.num_bodies())]
    # Turning about the peg body's origin at 1 rad/s about W's y, plus 0.1 m/s down: the tip, 8 cm from
    # the origin along the peg (pointing down), moves ω × p = (0, 1, 0) × (0, 0, −0.08) = (−0.08, 0, 0).
    velocities[peg] = SpatialVelocity(w=[0.0, 1.0, 0.0], v=[0.0, 0.0, -0.1])
    system.GetInputPort("body_spatial_velocities").FixValue(context, velocities)
    system.GetInputPort("step_contact_force").FixValue(context, [25.0])
    expected = staged_reward(s, H_D, gentle) - landing_penalty(s, 0.1, 25.0, H_D, 0.001, gentle)
    assert system.GetOutputPort("reward").Eval(context)[0] == pytest.approx(expected)
    assert expected < staged_reward(s, H_D, gentle) - 3.0  # 0.2 · 15 N, and 0.1 > the 0.05 m/s allowed
