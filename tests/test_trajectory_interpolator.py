"""TrajectoryInterpolator against the closed-form minimum-jerk profile."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from vt_drake.systems.trajectory_interpolator import TrajectoryInterpolator

T = 0.05
MAX = 0.01


def min_jerk(p0, p1, tau):
    """Rest-to-rest quintic: position, velocity, acceleration."""
    s = tau / T
    h = np.asarray(p1) - np.asarray(p0)
    pos = p0 + h * (10 * s**3 - 15 * s**4 + 6 * s**5)
    vel = h * (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    acc = h * (60 * s - 180 * s**2 + 120 * s**3) / T**2
    return np.concatenate([pos, vel, acc])


@pytest.fixture
def rig():
    system = TrajectoryInterpolator(T, MAX, action_port_name="policy.action")
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    x0 = np.array([0.6, 0.0, 0.2])
    system.GetInputPort("ee_pose").FixValue(context, np.concatenate([x0, [1, 0, 0, 0]]))
    system.GetInputPort("action").FixValue(context, [0.004, -0.002, 0.006])
    simulator.Initialize()
    return system, simulator, context, x0


def desired(system, context):
    return system.GetOutputPort("desired_state").Eval(context).copy()


def test_first_segment_is_the_closed_form(rig):
    system, simulator, context, x0 = rig
    target = x0 + [0.004, -0.002, 0.006]
    for tau in [0.0, 0.01, 0.025, 0.04]:
        simulator.AdvanceTo(tau + 1e-12)
        np.testing.assert_allclose(desired(system, context), min_jerk(x0, target, tau + 1e-12), atol=1e-9)


def test_exact_arrival_and_hold(rig):
    system, simulator, context, x0 = rig
    simulator.AdvanceTo(T)  # the next segment starts only at the update of t = T
    np.testing.assert_allclose(desired(system, context), np.concatenate([x0 + [0.004, -0.002, 0.006], np.zeros(6)]))


def test_continuity_across_policy_steps(rig):
    system, simulator, context, x0 = rig
    measured = x0.copy()
    target = x0 + [0.004, -0.002, 0.006]
    for k in range(1, 6):
        # New measurement and action at each boundary: the target jumps, the reference must not.
        simulator.AdvanceTo(k * T - 0.03)  # mid-segment; inputs are read only at k·T
        measured = measured + [0.003, 0.001, -0.002]
        action = np.array([(-1) ** k * 0.008, 0.005, -0.007])
        system.GetInputPort("ee_pose").FixValue(context, np.concatenate([measured, [1, 0, 0, 0]]))
        system.GetInputPort("action").FixValue(context, action)
        simulator.AdvanceTo(k * T)
        before = desired(system, context)
        np.testing.assert_allclose(before[:3], target, atol=1e-12)  # exact arrival at the previous target
        simulator.AdvanceTo(k * T + 1e-9)  # applies the update at k·T
        after = desired(system, context)
        np.testing.assert_allclose(after, before, atol=1e-5)  # 1e-9 s of motion: continuous p, v, a
        target = measured + action
        simulator.AdvanceTo(k * T + 0.02)
        assert np.linalg.norm(desired(system, context)[3:6]) > 0.05  # it does move towards the new target


def test_actions_are_clipped_per_component(rig):
    system, simulator, context, x0 = rig
    system.GetInputPort("action").FixValue(context, [0.5, -0.5, 0.003])
    simulator.AdvanceTo(2 * T)
    np.testing.assert_allclose(desired(system, context)[:3], x0 + [MAX, -MAX, 0.003], atol=1e-12)


def test_non_finite_action_names_the_port(rig):
    system, simulator, context, _ = rig
    system.GetInputPort("action").FixValue(context, [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"policy\.action: non-finite action"):
        simulator.AdvanceTo(T + 0.01)
