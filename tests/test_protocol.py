"""The evaluation protocol (rl.evaluation): the hold after a completion, and intervals over training seeds."""

from pathlib import Path

import numpy as np
import pytest

from vt_drake.closed_loop import build_closed_loop
from vt_drake.policies.heuristic import HeuristicPolicy
from vt_drake.rl.evaluation import HOLD, PROTOCOLS, pool_training_seeds, protocol_episode, t_interval
from vt_drake.rl.evaluation import held as outcome_held
from vt_drake.systems.task_reward import OUTCOMES, Stage


class PressAfterCompletion(HeuristicPolicy):
    """The heuristic until the insertion completes, then a full step down every policy step."""

    def __init__(self, scenario):
        super().__init__(scenario)
        self._stage = self.DeclareVectorInputPort("task.stage", 1)
        self._press = np.array([0.0, 0.0, -scenario.control.max_action])

    def act(self, context, state):
        action = super().act(context, state)
        return self._press if self._stage.Eval(context)[0] >= Stage.COMPLETED else action


@pytest.fixture(scope="module")
def heuristic_loop(scenario):
    return build_closed_loop(scenario, "heuristic")


def test_a_policy_that_presses_after_completing_counts_as_stopped(scenario):
    loop = build_closed_loop(scenario, PressAfterCompletion(scenario))
    at_completion = protocol_episode(loop, 0, 500, hold=0.0)  # stopped at the completion: it looked fine
    assert at_completion["outcome"] == "completed"
    held = protocol_episode(loop, 0, 500)
    assert held["outcome"] == "stopped" and held["stage"] == "completed"
    assert held["stop"].startswith("joint") and held["steps"] > at_completion["steps"]
    assert held["completion_steps"] is None and held["stop_time"] > held["completion_time"]
    # What a hold of 0 s would have said of the same episode, from its record alone.
    assert outcome_held(held, 0.0) == "completed" and outcome_held(held, HOLD) == "stopped"


def test_a_policy_that_completes_and_holds_counts_as_completed(heuristic_loop, scenario):
    record = protocol_episode(heuristic_loop, 0, 500)
    assert record["outcome"] == "completed" and record["stop"] is None
    period = scenario.control.policy_period
    # In control for the whole hold after the completion (the steps are whole policy periods).
    assert record["steps"] - record["completion_steps"] == pytest.approx(HOLD / period, abs=1.0)


def test_a_completion_at_the_horizon_is_held_past_it(heuristic_loop, scenario):
    full = protocol_episode(heuristic_loop, 0, 500)
    horizon = int(np.ceil(full["completion_steps"])) + 1  # completes one step before the horizon
    record = protocol_episode(heuristic_loop, 0, horizon)
    assert record["outcome"] == "completed" and record["completion_steps"] == full["completion_steps"]
    assert record["steps"] == full["steps"] > horizon  # the whole hold, past the horizon
    assert record["peak_contact_force"] == full["peak_contact_force"]
    # The paper's normalised reward counts the horizon's steps alone: at most 1.
    assert 0 < record["normalized_reward"] <= 1
    short = protocol_episode(heuristic_loop, 0, horizon - 3)  # not completed by its horizon: ends there
    assert short["outcome"] != "completed" and short["steps"] == horizon - 3


def test_a_shorter_hold_sees_only_the_stops_inside_it():
    stopped = {"outcome": "stopped", "completion_time": 3.0, "stop_time": 4.5}
    assert [outcome_held(stopped, h) for h in (1.0, 1.5, 2.0)] == ["completed", "stopped", "stopped"]
    before = {"outcome": "stopped", "completion_time": None, "stop_time": 2.0}  # stopped before completing
    assert outcome_held(before, 0.0) == "stopped"
    assert outcome_held({"outcome": "failed", "completion_time": None, "stop_time": None}, 1.0) == "failed"


def test_the_protocol_sets_are_disjoint_from_each_other_and_the_old_sets():
    sets = [range(s, s + p.episodes) for p in PROTOCOLS.values() for s in p.seeds]
    sets += [range(s, s + 50) for s in (2_000_000, 3_000_000, 4_000_000)]  # scored recipes before the protocol
    seeds = [seed for block in sets for seed in block]
    assert len(seeds) == len(set(seeds))
    assert PROTOCOLS["report"].hold == HOLD == 2.0 and len(PROTOCOLS["report"].seeds) == 3


def test_t_interval_closed_form():
    values = [111 / 150, 86 / 150, 115 / 150]  # the hole policy's three training seeds
    mean, sd = np.mean(values), np.std(values, ddof=1)
    lo, hi = t_interval(values)
    assert lo == pytest.approx(mean - 4.303 * sd / np.sqrt(3)) and hi == pytest.approx(mean + 4.303 * sd / np.sqrt(3))
    assert t_interval([0.9, 1.0]) == (pytest.approx(0.95 - 12.706 * np.std([0.9, 1.0], ddof=1) / np.sqrt(2)), 1.0)
    # Beyond the table: the Cornish-Fisher quantile (exact t(0.975, 20) = 2.0860).
    many = np.linspace(0.4, 0.6, 21)
    half = (t_interval(many)[1] - t_interval(many)[0]) / 2
    assert half / (np.std(many, ddof=1) / np.sqrt(21)) == pytest.approx(2.0860, abs=0.002)
    with pytest.raises(ValueError, match="two at least"):
        t_interval([0.5])


def _result(outcomes, first_seed):
    episodes = [
        {
            "seed": first_seed + i,
            "outcome": o,
            "stage": "completed" if o in ("completed", "stopped") else o,
            "stop": "joint 2: 61 N·m at 3.0 s" if o == "stopped" else None,
            "normalized_reward": 1.0 if o == "completed" else 0.0,
            "peak_contact_force": 50.0 + i,
            "saturation_share": 0.0,
            "completion_steps": 40.0 if o == "completed" else None,
        }
        for i, o in enumerate(outcomes)
    ]
    return {"per_episode": episodes, **{o: outcomes.count(o) / len(outcomes) for o in OUTCOMES}}


def test_pool_training_seeds_gives_each_seed_and_intervals_of_both_kinds():
    runs = {
        0: [_result(["completed"] * 9 + ["stopped"], 0), _result(["completed"] * 10, 100)],  # 19/20
        1: [_result(["completed"] * 5 + ["failed"] * 5, 0), _result(["completed"] * 6 + ["stopped"] * 4, 100)],  # 11/20
    }
    row = pool_training_seeds(runs)
    assert row["episodes"] == 40 and row["completed"] == 30 / 40 and row["stopped"] == 5 / 40
    seeds = row["training_seeds"]
    assert seeds["seeds"]["0"]["completed"] == 19 / 20 and seeds["seeds"]["1"]["completed"] == 11 / 20
    assert seeds["seeds"]["1"]["episodes"] == 20
    assert seeds["completed"]["mean"] == pytest.approx(0.75)
    assert seeds["completed"]["t_interval"] == pytest.approx(t_interval([0.95, 0.55]))
    # Over two seeds far apart the interval over seeds is far wider than the one over episodes.
    wilson = row["completed_interval"]
    assert seeds["completed"]["t_interval"][1] - seeds["completed"]["t_interval"][0] > 2 * (wilson[1] - wilson[0])
    one = pool_training_seeds({0: runs[0]})
    assert one["training_seeds"]["completed"]["t_interval"] is None
    with pytest.raises(ValueError, match="no training seed"):
        pool_training_seeds({})


def test_vt_pool_writes_a_row_and_refuses_runs_of_different_evaluations(tmp_path, capsys):
    import json

    from sims.pool import main

    args = {"scenario": "square", "clearance": None, "max_steps": 500, "hold": 2.0, "episodes": 10}
    runs = []
    for seed, outcomes in enumerate([["completed"] * 10, ["completed"] * 6 + ["stopped"] * 4]):
        runs.append(tmp_path / f"seed{seed}.json")
        runs[-1].write_text(json.dumps({"args": args, **_result(outcomes, 6_000_000)}))
    main([str(r) for r in runs] + ["--out", str(tmp_path / "row.json")])
    row = json.loads((tmp_path / "row.json").read_text())
    assert row["completed"] == 0.8 and row["training_seeds"]["seeds"][str(runs[1])]["stopped"] == 0.4
    assert "training seeds 100%, 60%: mean 80%" in capsys.readouterr().out
    # Before the protocol (no hold in its args: 1 s) is another evaluation: refused, naming what differs.
    old = tmp_path / "old.json"
    old.write_text(
        json.dumps({"args": {k: v for k, v in args.items() if k != "hold"}, **_result(["completed"] * 10, 6_000_000)})
    )
    with pytest.raises(ValueError, match="differ in hold"):
        main([str(runs[0]), str(old), "--out", str(tmp_path / "mixed.json")])
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"args": args, **_result(["completed"] * 10, 7_000_000)}))
    with pytest.raises(ValueError, match="different seeds"):
        main([str(runs[0]), str(other), "--out", str(tmp_path / "mixed.json")])


def test_a_checkpoint_copy_is_private_and_checked_against_its_hash(tmp_path, monkeypatch):
    """A file planted under the copy's name in the shared temp folder is never used: the copy lives in this
    user's 0700 folder and is written again whenever its bytes do not match the checkpoint's SHA-256."""
    import hashlib
    import os
    import stat
    import tempfile

    import ray

    from vt_drake.rl import evaluation

    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path))
    monkeypatch.setattr(ray, "get", lambda data: data)
    data = b"the real checkpoint"
    digest = hashlib.sha256(data).hexdigest()
    (tmp_path / f"vt-policy-{digest[:16]}.pt").write_bytes(b"planted")  # the old, predictable name
    path = evaluation._local((digest, data))
    assert Path(path).read_bytes() == data and Path(path).parent == tmp_path / f"vt-drake-{os.getuid()}"
    assert stat.S_IMODE(os.stat(Path(path).parent).st_mode) == 0o700
    Path(path).write_bytes(b"altered")  # a copy changed after it was written is written again
    assert Path(evaluation._local((digest, data))).read_bytes() == data
    os.chmod(Path(path).parent, 0o777)
    with pytest.raises(ValueError, match="not a private folder"):
        evaluation._local((digest, data))


def test_the_committed_protocol_table_is_what_its_command_writes(tmp_path):
    """results/protocol/table.md (and the pages that show it) regenerate from the committed evaluations."""
    from vt_drake.experiments.protocol import BEGIN, END, PAGES, ROOT, write_table

    results, _ = write_table(tmp_path)
    committed = (ROOT / "results/protocol/table.md").read_text()
    assert (tmp_path / "table.md").read_text() == committed and results
    for page in PAGES:
        assert f"{BEGIN}\n{committed}{END}" in (ROOT / page).read_text(), page
    for r in results:  # every row: three report sets of 50 for each of its training seeds
        assert r["episodes"] == 150 * len(r["training_seeds"]["seeds"]) >= r["completed"] + r["stopped"]
