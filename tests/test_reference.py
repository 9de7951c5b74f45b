"""docs/reference-generated.md is what ``python -m sims.reference`` writes from the code (it cannot drift)."""

from sims.reference import OUT, page
from vt_drake.recording.topics import TOPICS
from vt_drake.station import STATION_PORTS


def test_the_generated_reference_is_current():
    text = page()
    assert OUT.read_text() == text, "docs/reference-generated.md is stale: run python -m sims.reference"
    for name in STATION_PORTS["outputs"]:
        assert f"| `{name}` | output |" in text
    for topic in TOPICS:
        assert f"| `{topic.name}`" in text
    assert "| `external_torque_limits` |" in text and "### `vt_drake.rl.trpo.TrpoConfig`" in text
