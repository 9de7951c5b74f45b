"""The heuristic table's parts in closed form: the seeded belief error and the table's counts and forces."""

import numpy as np
import pytest

from vt_drake.heuristic_table import belief_offset, episode, table


def test_belief_offset_has_the_distance_in_a_seeded_direction():
    offsets = np.array([belief_offset(seed, 0.004) for seed in range(50)])
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), 0.004)
    np.testing.assert_array_equal(offsets[3], belief_offset(3, 0.004))  # reproducible per seed
    assert len({tuple(np.round(o, 9)) for o in offsets}) == 50  # each seed its own direction
    np.testing.assert_array_equal(belief_offset(5, 0.0), [0.0, 0.0])


def test_table_counts_outcomes_and_takes_median_max_and_time_weighted_saturation():
    def row(shape, outcome, steps, force, saturation, simulated):
        return {
            "shape": shape,
            "outcome": outcome,
            "steps": steps,
            "peak_contact_force": force,
            "saturation_share": saturation,
            "simulated_s": simulated,
        }

    rows = [
        row("square", "completed", 30, 40.0, 0.0, 2.0),
        row("square", "completed", 50, 60.0, 0.0, 2.0),
        row("square", "touched", 500, 10.0, 0.1, 6.0),
        row("round", "failed", 100, 900.0, 0.5, 1.0),
        row("round", "stopped", 20, 950.0, 0.0, 1.0),
    ]
    lines = table(rows, ["square", "round"]).splitlines()
    assert lines[0].split(" | ")[1:6] == ["completed", "inserted", "touched", "failed", "stopped"]
    # square: 2 completed, 1 touched; mean steps 193; median 40 N, max 60 N; saturation 0.6 s of 10 s
    assert lines[2] == "| square | 2/3 | 0/3 | 1/3 | 0/3 | 0/3 | 193 | 40 | 60 | 6.00 % |"
    # round: a protective stop is its own outcome; saturation 0.5 s of 2 s
    assert lines[3] == "| round | 0/2 | 0/2 | 0/2 | 1/2 | 1/2 | 60 | 925 | 950 | 25.00 % |"


def test_a_belief_error_is_refused_for_another_policy():
    with pytest.raises(ValueError, match="--belief-error applies to the heuristic policy, not 'random'"):
        episode(("square", 0, 0.002, "random", 0.004, 1.0))


@pytest.mark.slow
def test_the_heuristic_never_trips_the_protective_stop(tmp_path):
    """Seeds 0-5 of the square peg at 2 and 1 mm, and at 1 mm with its belief of the hole 2.5 mm off (it
    lands on the rim and searches): every episode completes, none stopped, and no joint comes within 15 %
    of its external-torque limit (the driver's 60, 60, 60, 30, 12, 12, 6 N·m). Seeds 0-19, the README's
    claim, are results/heuristic/stop-*.json (the same command with --episodes 20)."""
    import json

    from sims.heuristic_table import main
    from vt_drake.scenario import IIWA_EXTERNAL_TORQUE_LIMITS

    for name, args in {
        "2mm": [],
        "1mm": ["--clearance", "0.001"],
        "belief": ["--clearance", "0.001", "--belief-error", "0.0025"],
    }.items():
        out = tmp_path / f"{name}.json"
        main(["--shapes", "square", "--episodes", "6", "--out", str(out), *args])
        rows = json.loads(out.read_text())["episodes"]
        assert [r["outcome"] for r in rows] == ["completed"] * 6, name
        assert all(r["stop"] is None for r in rows)
        ratio = np.max([np.array(r["peak_external_torque"]) / IIWA_EXTERNAL_TORQUE_LIMITS for r in rows])
        assert 0.1 < ratio < 0.85, (name, ratio)  # it touches, and stays clear of every limit
