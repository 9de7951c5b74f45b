import dataclasses
import re

import pytest

from vt_drake.geometry import SHAPES
from vt_drake.scenario import (
    MAX_SCENARIO_BYTES,
    SafetyConfig,
    Scenario,
    dump_scenario,
    load_scenario,
    load_scenario_string,
    shipped_scenarios,
    with_clearance,
)


def test_one_shipped_scenario_per_shape():
    # One per shape; on the square peg also the paper's task without the protective stop, and the 1 mm hole.
    assert sorted(shipped_scenarios()) == sorted([*SHAPES, "square_no_stop", "square_1mm"])
    assert load_scenario("square").safety.enabled and not load_scenario("square_no_stop").safety.enabled
    assert dump_scenario(load_scenario("square_no_stop")) == dump_scenario(
        dataclasses.replace(load_scenario("square"), safety=SafetyConfig(enabled=False))
    )
    assert dump_scenario(load_scenario("square_1mm")) == dump_scenario(with_clearance(load_scenario("square"), 0.001))
    for name in SHAPES:
        scenario = load_scenario(name)
        assert scenario.peg.shape == name
        assert scenario.peg.clearance == 0.002
        assert scenario.plant_config.time_step == 0.001
        assert (scenario.camera.width, scenario.camera.height) == (128, 128)
        assert scenario.control.policy_period == 0.05 and scenario.control.control_period == 0.005
        assert scenario.ft.period == 0.001 and scenario.ft.window == 32


def test_yaml_round_trip_is_exact(tmp_path):
    scenario = load_scenario("hexagonal")
    path = tmp_path / "resolved.yaml"
    path.write_text(dump_scenario(scenario))
    again = load_scenario(path)
    assert dump_scenario(again) == dump_scenario(scenario)
    assert again.peg == scenario.peg and again.control == scenario.control


def test_unknown_key_is_named():
    with pytest.raises(ValueError, match=r"\['clearence'\]"):
        load_scenario_string("peg:\n  clearence: 0.001\n")


def test_bad_values_are_named():
    with pytest.raises(ValueError, match="peg.shape"):
        load_scenario_string("peg: {shape: oval}")
    with pytest.raises(ValueError, match="control.policy_period"):
        load_scenario_string("control: {policy_period: 0.052}")
    with pytest.raises(ValueError, match="reward.height_gain"):
        load_scenario_string("reward: {height_gain: 11.0}")  # above reward.lam = 10
    with pytest.raises(ValueError, match="peg.clearance"):
        load_scenario_string("peg: {clearance: 0.0}")
    with pytest.raises(FileNotFoundError, match="nonexistent.yaml"):
        load_scenario("nonexistent.yaml")


@pytest.mark.parametrize(
    "text, named",
    [
        ("safety: {external_torque_limits: [.nan, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]}", "safety.external_torque_limits[0]"),
        ("peg: {friction: .nan}", "peg.friction: nan must be finite"),
        ("control: {max_action: .inf}", "control.max_action: inf must be finite"),
        ("control: {kp: -.inf}", "control.kp: -inf must be finite"),
        ("control: {control_period: 0}", "control.control_period"),
        ("control: {policy_period: 0}", "control.policy_period"),
        ("duration: .inf", "duration"),
        ("duration: 1.0e9", "duration"),
        ("camera: {width: 100000, height: 100000}", "camera.width x camera.height"),
        ("ft: {window: 1000000000}", "ft.window"),
        ("heuristic: {search: random}", "heuristic.search: 'random' is not one of"),
        ("peg: {shape: square}\npeg: {shape: round}\n", "duplicate key 'peg'"),
        ("peg: {size: 0.02, size: 0.03}", "duplicate key 'size'"),
        ("x: !!python/object/apply:os.system [echo hacked]", "python/object/apply"),
        ("peg: [", "not an accepted YAML scenario"),
    ],
)
def test_hostile_scenario_values_are_refused_naming_the_key(text, named):
    with pytest.raises(ValueError, match=re.escape(named)):
        load_scenario_string(text)


def test_a_scenario_file_too_large_is_refused_before_it_is_parsed(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text("# padding\n" * (MAX_SCENARIO_BYTES // 10 + 1))
    with pytest.raises(ValueError, match="over the 1000000 a scenario may have"):
        load_scenario(path)
    path.write_bytes(b"\xff\xfe\x00peg")
    with pytest.raises(ValueError, match="not a text file"):
        load_scenario(path)


def test_with_clearance_changes_only_the_hole():
    scenario = load_scenario("square")
    tight = with_clearance(scenario, 0.001)
    assert tight.peg.clearance == 0.001 and scenario.peg.clearance == 0.002  # the loaded one is not mutated
    assert dump_scenario(tight) == dump_scenario(scenario).replace("clearance: 0.002", "clearance: 0.001")
    with pytest.raises(ValueError, match="peg.clearance"):
        with_clearance(scenario, -0.001)


def test_defaults_fill_what_a_file_leaves_out():
    scenario = load_scenario_string("peg: {clearance: 0.001}\n")
    assert scenario.peg.clearance == 0.001
    assert scenario.peg.shape == Scenario().peg.shape
    assert scenario.control == Scenario().control
