"""Collection: manifest, determinism, and resuming an interrupted run."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vt_drake.dataset.collect import collect, episode_spec
from vt_drake.dataset.manifest import MANIFEST, read_manifest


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
    varies = {"wall_s", "node"}  # how long it took, and where
    assert {k: v for k, v in redone.items() if k not in varies} == {k: v for k, v in lost.items() if k not in varies}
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


def _descendants(pid: int) -> list[int]:
    out, frontier = [], [pid]
    while frontier:
        children = [c for p in frontier for c in _children(p)]
        out += children
        frontier = children
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _running_episodes(pid: int) -> list[int]:
    """The Ray worker processes under ``pid`` that run an episode now (Ray titles them by their task)."""
    found = []
    for child in _descendants(pid):
        try:
            if "recorded_episode" in Path(f"/proc/{child}/cmdline").read_text():
                found.append(child)
        except OSError:
            continue
    return found


def _collector(folder, *flags):
    command = [sys.executable, "-m", "sims.collect", "--out", str(folder), "--workers", "2", *flags]
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _wait_for_episode(process, timeout=120.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        running = _running_episodes(process.pid)
        if running:
            return running
        time.sleep(0.2)
    raise AssertionError("no episode started")


@pytest.mark.slow
def test_workers_exit_when_the_collector_is_killed(tmp_path):
    """SIGTERM leaves no orphaned process holding a core: Ray's local instance goes with its driver."""
    process = _collector(tmp_path, "--episodes", "50")
    _wait_for_episode(process)
    family = _descendants(process.pid)
    process.send_signal(signal.SIGTERM)
    process.wait(30)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and any(_alive(pid) for pid in family):
        time.sleep(0.2)
    assert not [pid for pid in family if _alive(pid)]


@pytest.mark.slow
def test_a_killed_worker_is_retried_and_nothing_is_lost_or_doubled(tmp_path):
    process = _collector(tmp_path, "--episodes", "4", "--max-steps", "20", "--shapes", "square")
    victim = _wait_for_episode(process)[0]
    os.kill(victim, signal.SIGKILL)  # mid-episode
    assert process.wait(300) == 0
    rows = read_manifest(tmp_path)
    assert sorted(r["episode"] for r in rows) == list(range(4))  # each exactly once
    assert sorted(p.name for p in tmp_path.glob("*.mcap")) == sorted(r["file"] for r in rows)
    assert not list(tmp_path.glob("*.partial"))
    from vt_drake.recording.reader import open_log

    for row in rows:
        assert len(open_log(tmp_path / row["file"]).load_episode(0)["action"]) == row["steps"]


@pytest.mark.slow
def test_a_collection_runs_across_two_nodes(tmp_path):
    """A two-node Ray cluster on this machine (ray.cluster_utils.Cluster): episodes run on both nodes, the
    driver alone writes the folder, and the collection equals the one made on one machine."""
    import subprocess

    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    try:
        code = (
            "from vt_drake.dataset.collect import collect; "
            f"collect({str(tmp_path)!r}, episodes=4, shapes=['square'], max_steps=8, progress=False, "
            f"address={cluster.address!r})"
        )
        subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
    finally:
        cluster.shutdown()
    rows = read_manifest(tmp_path)
    assert sorted(r["episode"] for r in rows) == [0, 1, 2, 3]
    assert len({r["node"] for r in rows}) == 2  # both nodes ran episodes
    local = collect(tmp_path / "local", episodes=4, workers=1, shapes=["square"], max_steps=8, progress=False)
    same = {"episode", "seed", "policy", "steps", "outcome", "normalized_reward"}
    assert sorted(({k: r[k] for k in same} for r in rows), key=lambda r: r["episode"]) == sorted(
        ({k: r[k] for k in same} for r in local), key=lambda r: r["episode"]
    )
