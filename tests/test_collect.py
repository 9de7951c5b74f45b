"""Collection: manifest, determinism, and resuming an interrupted run."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vt_drake.dataset.collect import MANIFEST, collect, episode_spec, read_manifest


def test_plan_is_deterministic_and_mixes_policies():
    plan = [episode_spec(i, 7, ["square", "round"], 0.5, 0.004, 100) for i in range(40)]
    assert plan == [episode_spec(i, 7, ["square", "round"], 0.5, 0.004, 100) for i in range(40)]
    assert {s.policy for s in plan} == {"random", "heuristic"} and {s.shape for s in plan} == {"square", "round"}
    assert all(max(map(abs, s.belief_error)) <= 0.004 for s in plan)
    assert all(s.belief_error == (0.0, 0.0) for s in plan if s.policy == "random")


@pytest.mark.slow
def test_resume_redoes_only_what_is_missing(tmp_path):
    rows = collect(tmp_path, episodes=3, workers=1, shapes=["square"], max_steps=8, progress=False)
    assert sorted(r["episode"] for r in rows) == [0, 1, 2]
    files = {r["file"]: (tmp_path / r["file"]).stat().st_mtime_ns for r in rows}
    # Interrupt: the last episode's row never made it, its file was half-written.
    lines = (tmp_path / MANIFEST).read_text().splitlines()
    lost = json.loads(lines[-1])
    (tmp_path / MANIFEST).write_text("\n".join(lines[:-1]) + "\n")
    (tmp_path / lost["file"]).rename(tmp_path / (lost["file"] + ".partial"))
    again = collect(tmp_path, episodes=3, workers=1, shapes=["square"], max_steps=8, progress=False)
    assert sorted(r["episode"] for r in again) == [0, 1, 2] and len(read_manifest(tmp_path)) == 3
    assert not list(tmp_path.glob("*.partial"))
    redone = next(r for r in read_manifest(tmp_path) if r["episode"] == lost["episode"])
    assert {k: v for k, v in redone.items() if k != "wall_s"} == {k: v for k, v in lost.items() if k != "wall_s"}
    for name, mtime in files.items():
        if name != lost["file"]:
            assert (tmp_path / name).stat().st_mtime_ns == mtime  # finished episodes were not redone


def test_bad_manifest_row_is_named(tmp_path):
    (tmp_path / MANIFEST).write_text('{"episode": 0}\nnot json\n')
    with pytest.raises(ValueError, match=r"manifest.jsonl:2: not a JSON manifest row"):
        read_manifest(tmp_path)


def _children(pid: int) -> list[int]:
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            children.append(int(stat.parent.name))
    return children


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
def test_workers_exit_when_the_collector_is_killed(tmp_path):
    """SIGTERM leaves no orphaned worker holding a core (the pool cannot shut down by itself then)."""
    process = subprocess.Popen(
        [sys.executable, "-m", "sims.collect", "--out", str(tmp_path), "--episodes", "50", "--workers", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    workers = []
    while time.monotonic() < deadline and not list(tmp_path.glob("*.mcap.partial")):
        time.sleep(0.2)
    workers = [pid for pid in _children(process.pid) if "spawn_main" in Path(f"/proc/{pid}/cmdline").read_text()]
    assert workers, "no worker started"
    process.send_signal(signal.SIGTERM)
    process.wait(10)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
        time.sleep(0.2)
    assert not any(_alive(pid) for pid in workers)
