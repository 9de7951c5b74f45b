"""The closed loop against physical expectations at the operating point collection and RL explore.

Full-size (1 cm) actions at the corners of the start box, a press on the box top at the default
friction, the peg's stiffness, the start-up, and the heuristic's contact forces, all measured with
the plant's ground truth (tip pose, contact results), never with a relaxed parameter.
"""

import dataclasses
import itertools

import numpy as np
import pytest
from pydrake.common import RandomGenerator

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.policies.base import ActionSequencePolicy
from vt_drake.policies.heuristic import HeuristicPolicy
from vt_drake.probes import fixed_scenario, run_logged
from vt_drake.scenario import SafetyConfig, with_clearance
from vt_drake.systems.episode_statistics import peg_contact_force

EFFORT = np.array([320, 320, 176, 176, 110, 40, 40], dtype=float)  # iiwa14.md, N·m
FAR = [0.68, -0.12, 0.14]  # the corner of the start box farthest out and lowest: the largest Λ
NEAR = [0.52, 0.12, 0.2]
AWAY = (0.3, 0.3)  # the box out of the way for free-space motion
PORTS = ["robot.ee_pose", "control.torque", "control.saturated", "ft.wrench"]


def free_space(scenario, start, actions, duration):
    policy = ActionSequencePolicy(scenario.control.policy_period, actions)
    return run_logged(fixed_scenario(scenario, start, AWAY), policy, duration, PORTS)[2]


def rotation_deg(quaternions) -> float:
    """Largest angle (deg) between the first orientation and any later one."""
    return float(np.degrees(2 * np.arccos(np.clip(np.abs(quaternions @ quaternions[0]), 0, 1))).max())


@pytest.mark.parametrize("start", [FAR, NEAR])
@pytest.mark.parametrize("direction", [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
def test_a_full_size_step_is_tracked(scenario, start, direction):
    step = scenario.control.max_action * np.asarray(direction)
    log = free_space(scenario, start, [step], 0.25)
    p = log["robot.ee_pose"][:, :3]
    moved = p[-1] - p[0]
    along = moved @ direction
    assert abs(along - scenario.control.max_action) <= 0.1 * scenario.control.max_action
    assert np.linalg.norm(moved - along * np.asarray(direction)) <= 0.0005  # cross-axis error, m
    assert rotation_deg(log["robot.ee_pose"][:, 3:]) <= 0.5
    assert np.mean(log["control.saturated"][:, 0] > 0) <= 0.01
    assert np.max(np.abs(log["control.torque"]) / EFFORT) < 1.0


@pytest.mark.parametrize("start", [FAR, NEAR])
@pytest.mark.parametrize("axis", ["x", "z"])
def test_ten_full_steps_move_ten_centimetres_without_overshoot(scenario, start, axis):
    """Along x towards the box's side of the workspace (it ends at x = 0.7 m), or down."""
    direction = np.array([np.sign(0.6 - start[0]), 0.0, 0.0]) if axis == "x" else np.array([0.0, 0.0, -1.0])
    log = free_space(scenario, start, [scenario.control.max_action * direction] * 10, 1.0)
    p = log["robot.ee_pose"][:, :3]
    travel = (p - p[0]) @ direction
    assert 0.08 <= travel[-1] <= 0.11
    assert travel.max() <= 1.1 * 0.1  # no overshoot beyond 10 %
    assert np.mean(log["control.saturated"][:, 0] > 0) <= 0.01


def test_no_start_up_transient(scenario):
    """Zero action: the first torque is gravity compensation, and nothing moves or reads force."""
    log = free_space(scenario, FAR, [], 0.2)
    assert np.max(np.abs(log["control.torque"][0]) / EFFORT) <= 0.3
    p = log["robot.ee_pose"][:, :3]
    assert np.max(np.linalg.norm(p - p[0], axis=1)) <= 1e-4
    assert np.max(np.linalg.norm(log["ft.wrench"][:, :3], axis=1)) <= 0.2


def press(scenario, offset_x, duration, **peg):
    """The tip starts 3 mm above the box top, ``offset_x`` from the hole's centre, and pushes down 3 mm a step:
    the station's press physics, on the paper's task (a 6 cm/s landing trips the protective stop)."""
    start = [0.6 + offset_x, 0.0, scenario.box.top + 0.003]
    policy = ActionSequencePolicy(scenario.control.policy_period, [[0.0, 0.0, -0.003]] * 400)
    unstopped = dataclasses.replace(scenario, safety=SafetyConfig(enabled=False))
    loop, context, log = run_logged(fixed_scenario(unstopped, start, **peg), policy, duration, ["robot.ee_pose"])
    return loop, context, log["robot.ee_pose"][:, :3]


def test_a_push_down_on_the_box_top_does_not_slide_at_the_default_friction(scenario):
    assert scenario.peg.friction == scenario.box.friction == 0.3  # the defaults, not a raised friction
    _, _, p = press(scenario, 0.03, 1.3)
    touched = np.argmax(p[:, 2] < scenario.box.top)  # first 200 Hz sample with the tip at the top face
    assert 0 < touched < 60
    drift = np.linalg.norm(p[touched:, :2] - p[touched, :2], axis=1)
    assert drift[:200].max() <= 0.001  # ≤ 1 mm in the second after contact


def test_the_peg_is_stiff_under_a_50_newton_press(scenario):
    """A wider error bound presses at about 55 N: the peg sinks at most 0.3 mm into the box top."""
    strong = dataclasses.replace(scenario, control=dataclasses.replace(scenario.control, max_position_error=0.006))
    loop, context, p = press(strong, 0.03, 1.0)
    station = loop.station
    results = loop.diagram.GetOutputPort("plant.contact_results").Eval(context)
    peg = station.plant.GetCollisionGeometriesForBody(station.arm.peg_body)
    force = peg_contact_force(results, frozenset(peg), int(station.arm.peg_body.index()))
    assert force[2] >= 50.0  # the box pushes the peg up with at least 50 N (ground truth)
    assert np.linalg.norm(force[:2]) <= 0.3 * force[2]  # within the friction cone: held, not sliding
    assert strong.box.top - p[-40:, 2].mean() <= 0.0003


def test_an_off_centre_press_on_the_rim_is_not_pushed_into_the_hole(scenario):
    """2 mm off-centre at 2 mm clearance the peg's face overlaps the rim by 1 mm: a rigid face on an
    edge feels no sideways force, so the pressed peg stays on the rim (a soft peg slid in)."""
    _, _, p = press(scenario, 0.002, 1.3)
    assert p[-1, 2] > scenario.box.top - 0.0005
    assert abs(p[-1, 0] - p[0, 0]) <= 0.0003


def test_a_random_walk_down_comes_to_rest_on_the_table(scenario):
    """Full-size steps down beside the box: the workspace's floor (the table top) stops the target,
    so the peg lands gently instead of hitting the table at speed (375–580 N in random-policy
    episodes before the bound)."""
    policy = ActionSequencePolicy(scenario.control.policy_period, [[0.0, 0.0, -scenario.control.max_action]] * 25)
    start = [0.6, 0.12, 0.14]
    ports = ["robot.ee_pose", "task.peak_contact_force"]
    _, _, log = run_logged(fixed_scenario(scenario, start, (0.55, -0.15)), policy, 2.0, ports)
    assert abs(log["robot.ee_pose"][-1, 2]) <= 0.0002  # at rest on the table top
    assert log["task.peak_contact_force"][-1, 0] <= 100.0


def test_every_sampled_start_is_reachable(station):
    distribution = station.scenario.robot.initial_ee_position
    for corner in itertools.product(*zip(distribution.min, distribution.max, strict=True)):
        station.solve_initial_posture(np.array(corner))
    generator = RandomGenerator(0)
    for _ in range(2000):
        station.solve_initial_posture(distribution.Sample(generator))


@pytest.mark.parametrize("seed", [0, 6])
def test_the_heuristic_inserts_gently_with_the_exact_hole_pose(scenario, seed):
    """A second past completion counts: the landing at the bottom of the hole is gentle too."""
    result = run_episode(build_closed_loop(scenario, "heuristic"), seed, scenario.duration, settle=1.0)
    assert result.stage.name == "COMPLETED"
    assert result.final_time == pytest.approx(result.completion_time + 1.0, abs=1e-6)
    assert result.peak_contact_force > 5.0  # it did reach the bottom and press
    assert result.peak_contact_force <= 100.0
    assert result.saturation_share <= 0.01


@pytest.mark.slow
def test_the_heuristic_searches_compliantly_at_1_mm_clearance(scenario):
    """2.5 mm off at 1 mm clearance: it lands on the rim, presses at its set force and spirals in."""
    tight = with_clearance(scenario, 0.001)
    policy = HeuristicPolicy(tight, belief_error=(0.0025, 0.0))
    result = run_episode(build_closed_loop(tight, policy), 0, tight.duration, settle=1.0)
    assert policy.memory(policy.GetMyContextFromRoot(result.context))[1] > 10  # it did search...
    assert result.stage.name == "COMPLETED"  # ...found the hole...
    assert result.peak_contact_force <= 150.0  # ...and never pressed hard
