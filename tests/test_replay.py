"""Replay pages (vt-mcap html, vt-sim --html) in a real headless Chromium: the page loads with no console
error, and at its start the peg is above the box, at its end in the hole (pixels of the peg's and the box's
colours); a foreign log is a one-line error."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sims.mcap_cli import main as mcap
from sims.simulate import main as simulate
from vt_drake.recording.reader import RecoveredLogWarning

CHROMIUM = shutil.which("chromium")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium (setup.sh installs it as root)")


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    """vt-sim --html of a heuristic episode that completes (seed 3: in the hole at 2.3 s), run past it."""
    folder = tmp_path_factory.mktemp("replay")
    simulate(["--seed", "3", "--full", "--duration", "2.8", "--html", str(folder / "ep.html")])
    return folder / "ep.html"


def screenshots(path: Path) -> tuple[dict[str, np.ndarray], list[str], float]:
    import cv2

    from vt_drake.replay import screenshot_frames

    shots, errors, end = screenshot_frames(path, path.parent, CHROMIUM)
    return {k: cv2.cvtColor(cv2.imread(str(v)), cv2.COLOR_BGR2RGB) / 255.0 for k, v in shots.items()}, errors, end


def rows_of(image: np.ndarray, kind: str) -> np.ndarray:
    """Image rows of the peg's pixels (blue: station.PEG_COLOR) or the box's (green: BOX_COLOR), by the
    dominant channel, which lighting keeps."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    mask = (b > 0.5) & (b > 1.8 * g) & (r < 0.15) if kind == "peg" else (g > 0.45) & (g > 1.3 * r) & (g > 1.3 * b)
    return np.nonzero(mask)[0]


def test_the_replay_shows_the_peg_above_the_box_then_in_the_hole(page):
    images, errors, end = screenshots(page)
    assert errors == [] and end > 2.5
    start_peg, start_box = rows_of(images["start"], "peg"), rows_of(images["start"], "box")
    end_peg, end_box = rows_of(images["end"], "peg"), rows_of(images["end"], "box")
    assert min(len(start_peg), len(start_box), len(end_peg), len(end_box)) > 100  # both in view, both times
    assert start_peg.max() < start_box.min()  # the whole peg above the box's top edge in the image
    assert end_peg.max() > end_box.min()  # at the end the peg reaches into the box's outline: in the hole
    assert len(end_peg) < 0.8 * len(start_peg)  # and part of it is hidden in the hole


def refused(folder: Path, log: str, named: str) -> None:
    """``vt-mcap html LOG`` as a user runs it refuses ``log``: one line naming ``named``, exit 2, no page."""
    done = subprocess.run(
        [str(Path(sys.executable).parent / "vt-mcap"), "html", log, "--out", "ep.html"],
        cwd=folder, capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and named in done.stderr
    assert not (folder / "ep.html").exists()


def test_vt_mcap_html_of_a_foreign_file_is_one_line(tmp_path):
    (tmp_path / "notes.mcap").write_text("not a log")
    refused(tmp_path, "notes.mcap", "not an MCAP file")


def test_vt_mcap_html_writes_the_same_page_from_the_log(tmp_path, recorded):
    out = tmp_path / "ep.html"
    assert mcap(["html", str(recorded[0]), "--out", str(out)]) == 0
    text = out.read_text()
    assert "MeshCat.Viewer" in text and "VT_OVERLAY" in text and "golden.mcap: episode 0" in text
    assert mcap(["html", str(recorded[0]), "--out", str(out), "--episode", "3"]) == 2  # no such episode


def test_a_truncated_log_replays_what_it_holds_and_a_stub_is_one_line(tmp_path, recorded):
    """A log cut off by a killed process replays what was recorded (with the reader's recovery warning); a
    file cut inside its header is an error naming it."""
    data = recorded[0].read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    (tmp_path / "stub.mcap").write_bytes(data[:20])
    with pytest.warns(RecoveredLogWarning):
        assert mcap(["html", str(tmp_path / "cut.mcap"), "--out", str(tmp_path / "cut.html")]) == 0
    assert "MeshCat.Viewer" in (tmp_path / "cut.html").read_text()
    refused(tmp_path, "stub.mcap", "stub.mcap")
