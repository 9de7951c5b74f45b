"""Every vt-* command on bad input, as a user runs it (a subprocess): one line on stderr naming what was
wrong, exit status 2, no traceback, and no output file or folder left behind."""

import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent

CASES = [  # (command line, what the one line must name, outputs that must not appear)
    (["vt-sim", "--scenario", "nosuch"], "'nosuch'", []),
    (["vt-sim", "--scenario", "misspelt.yaml"], "['shap']", []),
    (["vt-sim", "--policy", "missing.pt", "--record", "run.mcap"], "missing.pt", ["run.mcap"]),
    (["vt-sim", "--seed", "-1"], "--seed", []),
    (["vt-sim", "--duration", "inf"], "--duration", []),
    (["vt-sim", "--scenario", "nomodel.yaml"], "robot.model_url", []),
    (["vt-sim", "--scenario", "unreachable.yaml"], "robot.initial_ee_position: no arm posture", []),
    (["vt-sim", "--duration", "1e9", "--full", "--record", "long.mcap"], "at most 3600", ["long.mcap"]),
    (["vt-collect", "--out", "col", "--states", "1" + "0" * 21], "at most", ["col"]),
    (["vt-sim", "--html", "notes.mcap/page.html"], "--html notes.mcap/page.html", []),  # checked before it runs
    (["vt-sim", "--png", "."], "--png .: is a folder", []),
    (["vt-evaluate", "--policy", "missing.pt", "--out", "ev"], "missing.pt", ["ev"]),
    (["vt-evaluate", "--policy", "heuristic", "--episodes", "0", "--out", "ev"], "--episodes", ["ev"]),
    (["vt-evaluate", "--policy", "heuristic", "--protocol", "report", "--seed", "1", "--out", "ev"], "--seed", ["ev"]),
    (["vt-pool", "missing.json", "--out", "row/pooled.json"], "missing.json", ["row"]),
    (["vt-evaluate", "--policy", "notes.pt", "--out", "ev"], "notes.pt: not a vt_drake checkpoint", ["ev"]),
    (["vt-train-policy", "--representation", "missing.pt", "--out", "tp"], "missing.pt", ["tp"]),
    (["vt-train-policy", "--config", "twice.yaml", "--out", "tp"], "duplicate key 'episodes'", ["tp"]),
    (["vt-train-policy", "--config", "code.yaml", "--out", "tp"], "python/object/apply", ["tp"]),
    (["vt-heuristic-table", "--clearance", "-0.001", "--out", "ht/t.json"], "--clearance", ["ht"]),
    (["vt-collect", "--out", "col", "--states", "-5"], "--states", ["col"]),
    (["vt-dataset-viz", "missing_dir", "--out", "viz"], "missing_dir", ["viz"]),
    (["vt-mcap", "plot", "notes.mcap", "--out", "x.png"], "not an MCAP file", ["x.png"]),
    (["vt-mcap", "info", "missing.mcap"], "missing.mcap", []),
    (["vt-mcap", "plot", "missing.mcap", "--out", "notes.mcap/x.png"], "--out notes.mcap/x.png", []),
    (["vt-train-repr", "--collection", "missing", "--out", "tr"], "missing", ["tr"]),
    (["vt-probe", "--collection", "missing", "--representation", "missing.pt", "--out", "pr"], "missing", ["pr"]),
    (["vt-train-locator", "--representation", "missing.pt", "--out", "tl"], "missing.pt", ["tl"]),
    (["vt-ablation", "--collection", "missing", "--out", "ab"], "missing", ["ab"]),
    (["vt-transfer", "--out", "tf", "--clearances", "-1"], "--clearances", ["tf"]),
    (
        ["vt-robot", "--lcm-url", "memq://", "--wait", "0.2", "--record", "hw.mcap"],
        "no CAMERA_IMAGES, IIWA",
        ["hw.mcap"],
    ),
    (["vt-robot", "--lcm-url", "memq://", "--policy", "heuristic"], "'task.peg_in_hole'", []),
    (["vt-sim-driver", "--box", "0.6"], "--box", []),
]


@pytest.mark.parametrize("argv, named, outputs", CASES, ids=[" ".join(c[0][:3]) for c in CASES])
def test_bad_input_is_one_line_and_exit_status_2(tmp_path, argv, named, outputs):
    (tmp_path / "misspelt.yaml").write_text("peg: {shap: square}\n")
    (tmp_path / "notes.mcap").write_text("not a log\n")
    (tmp_path / "notes.pt").write_text("not a checkpoint\n")
    (tmp_path / "twice.yaml").write_text("episodes: 5\nepisodes: 6\n")
    (tmp_path / "nomodel.yaml").write_text("robot: {model_url: package://vt_drake_models/iiwa14/nosuch.sdf}\n")
    (tmp_path / "unreachable.yaml").write_text("robot: {initial_ee_position: {min: [5, 5, 5], max: [5, 5, 5]}}\n")
    (tmp_path / "code.yaml").write_text("x: !!python/object/apply:os.system [touch pwned]\n")
    done = subprocess.run([str(BIN / argv[0]), *argv[1:]], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(lines) == 1 and lines[0].startswith(argv[0] + ":") and named in lines[0], done.stderr
    assert "Traceback" not in done.stderr
    for output in outputs:
        assert not (tmp_path / output).exists(), output


def test_debug_shows_the_traceback(tmp_path):
    done = subprocess.run(
        [str(BIN / "vt-sim"), "--scenario", "nosuch", "--debug"], cwd=tmp_path, capture_output=True, text=True
    )
    assert done.returncode != 0 and "Traceback" in done.stderr and "FileNotFoundError" in done.stderr


def test_sigterm_closes_the_log_as_ctrl_c_does_and_exits_143(tmp_path):
    import signal
    import time

    from vt_drake.recording.reader import open_log

    log = tmp_path / "term.mcap"
    process = subprocess.Popen(
        [str(BIN / "vt-sim"), "--record", str(log), "--duration", "20", "--full"],
        cwd=tmp_path,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 90

    def recorded() -> int:  # the log is written beside its path until it is closed
        return sum(p.stat().st_size for p in tmp_path.glob(".term.mcap.*.partial"))

    while recorded() < 200_000 and time.monotonic() < deadline:
        time.sleep(0.2)  # the episode is running and recording
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    assert stderr.strip().splitlines() == [f"vt-sim: terminated; {log} is finalised up to the interruption"]
    episode = open_log(log).episodes()[0]  # closed: no recovery needed, the episode record written
    assert open_log(log).recovered is None and episode.info["error"].startswith("Terminated")
    assert episode.end_ns > 0


def test_sigterm_stops_a_collection_cleanly_and_it_resumes(tmp_path):
    """vt-collect on SIGTERM: no Ray stack dump, exit 143, the manifest holds whole episodes, and the same
    command completes the collection."""
    import signal
    import time

    out = tmp_path / "col"
    argv = [str(BIN / "vt-collect"), "--out", str(out), "--episodes", "6", "--max-steps", "20"]
    process = subprocess.Popen(argv, cwd=tmp_path, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not ((out / "manifest.jsonl").exists() and (out / "manifest.jsonl").read_text()):
        assert time.monotonic() < deadline and process.poll() is None
        time.sleep(0.2)  # the first episode is in
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, stderr
    assert stderr.strip().splitlines()[-1] == "vt-collect: terminated" and "SIGTERM received" not in stderr
    done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    assert len((out / "manifest.jsonl").read_text().splitlines()) == 6
