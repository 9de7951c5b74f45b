"""The diagram in short runs: every scenario, exported ports, determinism, bad input."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgb8U

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.policies import make_constant_policy
from vt_drake.policies.heuristic import HeuristicPolicy
from vt_drake.scenario import SEARCHES, load_scenario, shipped_scenarios
from vt_drake.station import STATION_PORTS


def port_names(diagram, kind):
    count = diagram.num_input_ports() if kind == "inputs" else diagram.num_output_ports()
    get = diagram.get_input_port if kind == "inputs" else diagram.get_output_port
    return [get(i).get_name() for i in range(count)]


def test_exported_ports(station):
    assert port_names(station.diagram, "inputs") == ["policy.action"]
    assert port_names(station.diagram, "outputs") == STATION_PORTS["outputs"]


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_every_shipped_scenario_builds_and_runs(name):
    loop = build_closed_loop(load_scenario(name), "random")
    result = run_episode(loop, seed=1, duration=0.2)
    assert result.final_time == pytest.approx(0.2)
    assert result.steps == 4
    assert np.all(np.isfinite(result.final_state))


def test_camera_images(scenario):
    loop = build_closed_loop(scenario, make_constant_policy([0.0, 0.0, 0.0]))
    result = run_episode(loop, seed=0, duration=0.05)
    rgb = result.station_output(loop, "camera.rgb")
    depth = result.station_output(loop, "camera.depth")
    label = result.station_output(loop, "camera.label")
    assert isinstance(rgb, ImageRgb8U) and rgb.data.shape == (128, 128, 3) and rgb.data.dtype == np.uint8
    assert isinstance(depth, ImageDepth32F) and isinstance(label, ImageLabel16I)
    seen = np.isfinite(depth.data) & (depth.data > 0)
    assert 0.3 < np.median(depth.data[seen]) < 2.0  # metres: the scene is in front of the camera
    plant = loop.station.plant
    bodies = {int(plant.GetBodyByName(n).index()) for n in ("peg", "box", "table_top", "iiwa_link_7")}
    assert bodies <= set(np.unique(label.data).tolist())  # per-pixel body ids
    assert rgb.data.std() > 10  # not a blank image


def test_same_seed_same_final_state(scenario):
    """The loop's one Simulator is reused: an episode is the same whatever ran on the loop before it."""
    loop = build_closed_loop(scenario, "random")
    a = run_episode(loop, seed=7, duration=0.3)
    a_state, a_reward = a.final_state, a.reward_sum
    c = run_episode(loop, seed=8, duration=0.3).final_state
    b = run_episode(loop, seed=7, duration=0.3)
    np.testing.assert_array_equal(a_state, b.final_state)
    assert a_reward == b.reward_sum and b.steps == 6
    assert not np.array_equal(a_state, c)
    fresh = run_episode(build_closed_loop(scenario, "random"), seed=8, duration=0.3)
    np.testing.assert_array_equal(c, fresh.final_state)


def test_belief_error_is_an_episode_parameter(scenario):
    """One heuristic loop serves any belief: set per episode, it acts as a policy built with that belief."""
    built = build_closed_loop(scenario, HeuristicPolicy(scenario, belief_error=(0.004, -0.002)))
    expected = run_episode(built, seed=3, duration=0.5).final_state
    shared = build_closed_loop(scenario, "heuristic")
    exact = run_episode(shared, seed=3, duration=0.5).final_state.copy()
    result = run_episode(
        shared, seed=3, duration=0.5, configure=lambda c: shared.policy.set_belief_error(c, (0.004, -0.002))
    )
    np.testing.assert_array_equal(result.final_state, expected)
    assert not np.array_equal(exact, expected)
    again = run_episode(shared, seed=3, duration=0.5).final_state  # reset restores the constructor's belief
    np.testing.assert_array_equal(again, exact)


def test_nan_action_is_an_error_naming_the_port(scenario):
    loop = build_closed_loop(scenario, make_constant_policy([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match=r"policy\.action: non-finite action \[0\.0, nan, 0\.0\]"):
        run_episode(loop, seed=0, duration=0.2)


def test_policy_input_without_a_station_output_is_named(scenario):
    from vt_drake.policies.base import PolicySystem

    class Wants(PolicySystem):
        def __init__(self):
            super().__init__(0.05)
            self.DeclareVectorInputPort("robot.ee_acceleration", 6)

    with pytest.raises(ValueError, match="robot.ee_acceleration"):
        build_closed_loop(scenario, Wants())


@pytest.mark.slow
def test_heuristic_inserts_end_to_end(scenario):
    loop = build_closed_loop(scenario, "heuristic")
    result = run_episode(loop, seed=3, duration=scenario.duration)
    assert result.stage.name == "COMPLETED"
    assert result.steps <= 500
    assert result.station_output(loop, "task.peg_in_hole")[2] < -(scenario.box.hole_depth - 0.003)


@pytest.mark.slow
@pytest.mark.parametrize("search", SEARCHES)
def test_heuristic_searches_when_its_belief_is_off(scenario, search):
    """4 mm off (twice the clearance): it lands on the rim, spirals (on its clock, or from the tip's offset),
    finds the hole, inserts."""
    scenario = dataclasses.replace(scenario, heuristic=dataclasses.replace(scenario.heuristic, search=search))
    policy = HeuristicPolicy(scenario, belief_error=(0.004, 0.0))
    loop = build_closed_loop(scenario, policy)
    result = run_episode(loop, seed=0, duration=scenario.duration)
    _, search_steps = policy.memory(policy.GetMyContextFromRoot(result.context))
    assert search_steps > 50  # it did search...
    assert result.stage.name == "COMPLETED"  # ...and found the hole


def test_the_clock_free_spiral_walks_the_archimedean_spiral(scenario):
    """``search: offset``: from any offset the next point is turned by v / r and moved out by b v / r (b = pitch
    / 2π): about v a step; iterated from the centre it traces r = b θ out to spiral_max, with no clock."""
    policy = HeuristicPolicy(scenario)
    c = scenario.heuristic
    b, v = c.spiral_pitch / (2 * np.pi), c.spiral_speed
    r = 0.003
    point = policy.spiral_from([0.0, r])
    np.testing.assert_allclose(np.hypot(*point), r + b * v / r, rtol=1e-12)
    np.testing.assert_allclose(np.arctan2(point[1], point[0]), np.pi / 2 + v / r, rtol=1e-12)
    assert np.hypot(*(point - [0.0, r])) == pytest.approx(v, rel=0.01)
    offset, turned = np.zeros(2), 0.0
    for _ in range(1000):  # about 800 steps (40 s) out to 8 mm: arc b θ² / 2 at v a step
        following = policy.spiral_from(offset)
        turned += (np.arctan2(following[1], following[0]) - np.arctan2(offset[1], offset[0])) % (2 * np.pi)
        offset = following
        if np.hypot(*offset) >= c.spiral_max:
            break
        assert np.hypot(*offset) == pytest.approx(b * turned, abs=1.5 * b)  # r = b θ, from radius b at the start
    assert np.hypot(*offset) == pytest.approx(c.spiral_max)


def test_the_arm_spiral_steps_along_its_arm_and_undoes_a_radial_error(scenario):
    """``search: arm``: the next point lies on r = b θ, v on from the arm through the offset's angle (arc of
    the spiral, to 1 %); an offset off that arm by under half the pitch, inward or outward, gives the same
    point; iterated from the centre with a steady inward error of 0.05 mm a step it still reaches spiral_max
    in the steps it takes without one, where the offset spiral (growing by b v / r, 0.013 mm at 3 mm) stalls."""
    policy = HeuristicPolicy(scenario)
    c = scenario.heuristic
    b, v = c.spiral_pitch / (2 * np.pi), c.spiral_speed
    theta = 2 * np.pi * 6 + 1.0  # on the arm: r = b θ, about 3 mm
    on_arm = b * theta * np.array([np.cos(theta), np.sin(theta)])
    point = policy.spiral_arm(on_arm)
    following = theta + v / (b * theta)
    np.testing.assert_allclose(point, b * following * np.array([np.cos(following), np.sin(following)]), rtol=1e-12)
    assert np.hypot(*(point - on_arm)) == pytest.approx(v, rel=0.01)
    for error in (-0.45, -0.2, 0.2, 0.45):  # in pitches, radially
        off_arm = on_arm * (1 + error * c.spiral_pitch / (b * theta))
        np.testing.assert_allclose(policy.spiral_arm(off_arm), point, rtol=1e-12)
    for step_from, reached in ((policy.spiral_arm, c.spiral_max - 1e-4), (policy.spiral_from, 0.001)):
        offset, steps = np.zeros(2), 0
        while np.hypot(*offset) < reached and steps < 2000:
            offset = step_from(offset)
            offset = offset - 5e-5 * offset / np.hypot(*offset)  # the student's steady inward bias
            steps += 1
        if step_from == policy.spiral_arm:
            assert steps <= 800  # the spiral's own 781 steps out, bias or none
        else:
            assert steps == 2000  # the offset spiral stalls: it never leaves 1 mm


@pytest.mark.parametrize("duration, steps", [(0.3, 6), (0.7, 14), (1.0, 20)])
def test_every_policy_step_counts_whatever_the_float_grid(scenario, duration, steps):
    """6 · 0.05 is 0.30000000000000004 > 0.3: Drake has not dispatched the step at 0.3 when it stops."""
    result = run_episode(build_closed_loop(scenario, "random"), seed=0, duration=duration)
    assert result.steps == steps
