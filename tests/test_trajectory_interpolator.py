"""TrajectoryInterpolator against an independent moving average of the ideal target path."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from vt_drake.systems.trajectory_interpolator import TrajectoryInterpolator

T = 0.05
MAX = 0.01
N = 2  # smoothing steps
LEAD = 0.03


@pytest.fixture
def rig():
    system = TrajectoryInterpolator(T, MAX, N, LEAD, action_port_name="policy.action")
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    x0 = np.array([0.6, 0.0, 0.2])
    system.GetInputPort("ee_pose").FixValue(context, np.concatenate([x0, [1, 0, 0, 0]]))
    system.GetInputPort("action").FixValue(context, [0.004, -0.002, 0.006])
    return system, simulator, context, x0


def desired(system, context):
    return system.GetOutputPort("desired_state").Eval(context).copy()


def moving_average_of_ideal(t, x0, targets):
    """Reference by numeric quadrature: the mean over [t − N T, t] of the path that moves linearly
    from each target to the next during one period (targets[k] reached at (k + 1) T; x0 before 0)."""
    points = np.concatenate([[x0], targets])

    def ideal(s):
        if s <= 0:
            return x0
        k = min(int(s // T), len(targets) - 1)
        u = min(s - k * T, T) / T
        return points[k] + u * (points[k + 1] - points[k])

    s = np.linspace(t - N * T, t, 4001)
    return np.trapezoid([ideal(si) for si in s], s, axis=0) / (N * T)


def test_before_initialisation_the_reference_is_the_measured_position_at_rest(rig):
    system, _, context, x0 = rig
    np.testing.assert_array_equal(desired(system, context), np.concatenate([x0, np.zeros(6)]))


def test_a_step_is_the_moving_average_of_the_ideal_path(rig):
    system, simulator, context, x0 = rig
    action = np.array([0.004, -0.002, 0.006])
    simulator.Initialize()
    for t in [0.01, 0.03, 0.05, 0.07, 0.1, 0.12, 0.149]:
        system.GetInputPort("action").FixValue(context, action if t <= T else np.zeros(3))
        simulator.AdvanceTo(t)
        np.testing.assert_allclose(
            desired(system, context)[:3], moving_average_of_ideal(t, x0, [x0 + action]), atol=1e-8
        )
    simulator.AdvanceTo(3 * T + 1e-9)
    np.testing.assert_allclose(desired(system, context), np.concatenate([x0 + action, np.zeros(6)]), atol=1e-12)


def test_velocity_is_its_derivative_and_continuous_and_acceleration_is_bounded(rig):
    system, simulator, context, x0 = rig
    rng = np.random.default_rng(0)
    simulator.Initialize()
    previous, dt = desired(system, context), 1e-4
    for k in range(12):
        action = rng.choice([-MAX, MAX], size=3)  # full-size reversals: the largest acceleration
        system.GetInputPort("action").FixValue(context, action)
        for t in np.arange(k * T + dt, (k + 1) * T + dt / 2, dt):
            simulator.AdvanceTo(t)
            now = desired(system, context)
            np.testing.assert_allclose(now[3:6], previous[3:6], atol=2 * MAX / (N * T**2) * dt + 1e-9)
            np.testing.assert_allclose((now[:3] - previous[:3]) / dt, (now[3:6] + previous[3:6]) / 2, atol=1e-7)
            assert np.all(np.abs(now[6:]) <= 2 * MAX / (N * T**2) + 1e-9)  # 8 m/s² per axis at most
            previous = now


def test_unfinished_motion_carries_over(rig):
    """Ten full steps while the measured tip stands still move the target by 10 cm (the anti-windup
    bound is per axis from the measured tip, and the test keeps it out of the way)."""
    system, simulator, context, x0 = rig
    simulator.Initialize()
    for k in range(10):
        system.GetInputPort("action").FixValue(context, [MAX, 0.0, 0.0])
        system.GetInputPort("ee_pose").FixValue(context, np.concatenate([x0 + [k * MAX, 0, 0], [1, 0, 0, 0]]))
        simulator.AdvanceTo(k * T + 1e-9)
    system.GetInputPort("action").FixValue(context, np.zeros(3))
    simulator.AdvanceTo(12 * T + 1e-9)
    np.testing.assert_allclose(system.target(context), x0 + [0.1, 0, 0], atol=1e-12)
    np.testing.assert_array_equal(system.GetOutputPort("target").Eval(context), system.target(context))
    np.testing.assert_allclose(desired(system, context), np.concatenate([x0 + [0.1, 0, 0], np.zeros(6)]), atol=1e-12)


def test_a_blocked_tip_bounds_the_target(rig):
    """The measured tip stays put (contact): the target stops max_lead beyond it, per axis."""
    system, simulator, context, x0 = rig
    system.GetInputPort("action").FixValue(context, [0.0, 0.0, -MAX])
    simulator.Initialize()
    simulator.AdvanceTo(20 * T + 1e-9)
    np.testing.assert_allclose(system.target(context), x0 + [0, 0, -LEAD], atol=1e-12)


def test_actions_are_clipped_per_component(rig):
    system, simulator, context, x0 = rig
    system.GetInputPort("action").FixValue(context, [0.5, -0.5, 0.003])
    simulator.Initialize()
    simulator.AdvanceTo(1e-9)
    np.testing.assert_allclose(system.target(context), x0 + [MAX, -MAX, 0.003], atol=1e-12)


def test_non_finite_action_names_the_port(rig):
    system, simulator, context, _ = rig
    system.GetInputPort("action").FixValue(context, [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match=r"policy\.action: non-finite action"):
        simulator.AdvanceTo(T + 0.01)


def test_the_target_stays_in_the_workspace():
    system = TrajectoryInterpolator(T, MAX, N, LEAD, workspace=([0.5, -0.02, 0.0], [0.62, 0.1, 0.3]))
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    x0 = np.array([0.6, 0.0, 0.005])
    system.GetInputPort("ee_pose").FixValue(context, np.concatenate([x0, [1, 0, 0, 0]]))
    system.GetInputPort("action").FixValue(context, [MAX, -MAX, -MAX])
    simulator.Initialize()
    simulator.AdvanceTo(15 * T + 1e-9)
    np.testing.assert_allclose(system.target(context), [0.62, -0.02, 0.0], atol=1e-12)  # bounds inside max_lead
