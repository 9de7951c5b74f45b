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
    def row(shape, stage, steps, force, saturation, simulated):
        return {
            "shape": shape,
            "stage": stage,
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
    ]
    lines = table(rows, ["square", "round"]).splitlines()
    assert lines[0].split(" | ")[1:5] == ["completed", "inserted", "touched", "failed"]
    # square: 2 completed, 1 touched; mean steps 193; median 40 N, max 60 N; saturation 0.6 s of 10 s
    assert lines[2] == "| square | 2/3 | 0/3 | 1/3 | 0/3 | 193 | 40 | 60 | 6.00 % |"
    assert lines[3] == "| round | 0/1 | 0/1 | 0/1 | 1/1 | 100 | 900 | 900 | 50.00 % |"


def test_a_belief_error_is_refused_for_another_policy():
    with pytest.raises(ValueError, match="--belief-error applies to the heuristic policy, not 'random'"):
        episode(("square", 0, 0.002, "random", 0.004, 1.0))
