"""Hostile input, property-based: any scenario value and any flipped byte of a log (docs/reliability.md)."""

import math
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vt_drake.recording.reader import DamagedLogWarning, LogError, RecoveredLogWarning, open_log
from vt_drake.scenario import load_scenario_string

# Numeric keys a scenario file sets, across its sections (the protective stop's limits among them).
KEYS = [
    "duration",
    "control.policy_period",
    "control.control_period",
    "control.max_action",
    "control.kp",
    "control.max_lead",
    "peg.size",
    "peg.clearance",
    "peg.friction",
    "box.hole_depth",
    "reward.eps_bottom",
    "reward.stop_reward",
    "safety.max_contact_force",
    "ft.period",
]
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, 1e300, -1.0, math.nan, math.inf, -math.inf]),
)


def _yaml(key: str, value: float) -> str:
    *path, last = key.split(".")
    text = f"{last}: {value!r}".replace("nan", ".nan").replace("inf", ".inf")
    for part in reversed(path):
        text = f"{part}: {{{text}}}"
    return text


@given(key=st.sampled_from(KEYS), value=NUMBERS)
@settings(max_examples=150, deadline=None, derandomize=True)
def test_any_scenario_number_loads_finite_or_is_refused_naming_its_key(key, value):
    try:
        scenario = load_scenario_string(_yaml(key, value))
    except ValueError as error:  # refused: one message naming what was wrong
        assert "scenario <string>" in str(error)
        if not math.isfinite(value):
            assert key.split(".")[-1] in str(error)
        return
    section, _, name = key.rpartition(".")
    loaded = getattr(getattr(scenario, section) if section else scenario, name)
    assert math.isfinite(loaded) and loaded == value


@given(limit=NUMBERS, joint=st.integers(0, 6))
@settings(max_examples=60, deadline=None, derandomize=True)
def test_the_protective_stop_limits_load_positive_and_finite_or_are_refused(limit, joint):
    limits = [60.0, 60.0, 60.0, 30.0, 12.0, 12.0, 6.0]
    limits[joint] = limit
    try:
        scenario = load_scenario_string(
            f"safety: {{external_torque_limits: {limits!r}}}".replace("nan", ".nan").replace("inf", ".inf")
        )
    except ValueError as error:
        assert "safety.external_torque_limits" in str(error)
        return
    assert all(math.isfinite(t) and t > 0 for t in scenario.safety.external_torque_limits)


@pytest.fixture(scope="module")
def log_bytes(tmp_path_factory):
    """A short recorded heuristic episode (several chunks) and what it reads back as, intact."""
    from vt_drake.closed_loop import build_closed_loop, run_episode
    from vt_drake.recording.recorder import McapSink
    from vt_drake.scenario import load_scenario

    scenario = load_scenario("square")
    path = tmp_path_factory.mktemp("hostile") / "intact.mcap"
    with McapSink(path, scenario, chunk_size=1 << 16) as sink:
        run_episode(build_closed_loop(scenario, "heuristic", record=True), 0, 0.4, stop_on_completion=False, sink=sink)
    log = open_log(path)
    messages = {(topic, t): data for topic, _, t, data in log.raw_messages()}
    return path.read_bytes(), messages, log.metadata


@given(position=st.floats(0, 1, exclude_max=True), bit=st.integers(0, 7))
@settings(
    max_examples=120, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_a_flipped_bit_anywhere_in_a_log_never_reads_back_as_other_data(log_bytes, tmp_path, position, bit):
    """Any single flipped bit: the log is refused, or read with the damaged part named and left out; what it
    returns (messages, metadata) is always what was written."""
    data, messages, metadata = log_bytes
    damaged = bytearray(data)
    damaged[int(position * len(data))] ^= 1 << bit
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(damaged))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", (DamagedLogWarning, RecoveredLogWarning))
        try:
            log = open_log(path)
            read = {(topic, t): payload for topic, _, t, payload in log.raw_messages()}
        except LogError:
            return
    assert all(messages.get(key) == payload for key, payload in read.items())
    assert all(log.metadata[k] == metadata[k] for k in log.metadata)
