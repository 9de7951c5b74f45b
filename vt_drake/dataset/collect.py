"""Parallel collection of episodes to MCAP, with a manifest that makes runs resumable.

Episode i of a collection is fully determined by (collection seed, i): its
peg shape, seed, and policy (the paper's mix: a random policy, and the
heuristic, which makes contact; its belief of the hole centre is off by up to
``belief_error`` so that it also slides and searches). Episodes run as Ray
tasks (``vt_drake.cluster``: this machine's cores, or a cluster's), each
recording into its worker's own temporary folder and returning the file's
bytes with its manifest row; the driver alone writes the collection folder:
``ep_NNNNNN.mcap.partial``, renamed when complete, and only then the row
appended to ``manifest.jsonl``. A worker killed mid-episode is retried; an
interrupted driver resumes by skipping the rows already there and redoing the
rest; a half-written file never appears in the manifest, and no episode twice.
"""

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vt_drake.cluster import connect, run
from vt_drake.dataset.manifest import MANIFEST, read_manifest
from vt_drake.geometry import SHAPES


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    index: int
    shape: str
    seed: int
    policy: str  # "random" or "heuristic"
    belief_error: tuple[float, float]  # m, heuristic only
    max_steps: int

    @property
    def file(self) -> str:
        return f"ep_{self.index:06d}.mcap"


MAX_EPISODES = 10**6  # a collection's stated maximum: the paper's dataset is 10^5 states, about 26 GB labelled
MAX_STATES = 10**8


def episode_spec(index: int, collection_seed: int, shapes, random_share: float, belief_error: float, max_steps: int):
    """The deterministic plan of episode ``index``."""
    rng = np.random.default_rng([collection_seed, index])
    policy = "random" if rng.random() < random_share else "heuristic"
    error = tuple(rng.uniform(-belief_error, belief_error, 2).tolist()) if policy == "heuristic" else (0.0, 0.0)
    shape = shapes[int(rng.integers(len(shapes)))]
    return EpisodeSpec(index, shape, int(rng.integers(2**31)), policy, error, max_steps)


def record_episode(spec: EpisodeSpec, folder: str) -> dict:
    """Simulates and records one episode; returns its manifest row."""
    from vt_drake.closed_loop import run_episode, shared_loop
    from vt_drake.recording.recorder import McapSink
    from vt_drake.scenario import dump_scenario, load_scenario

    shipped = load_scenario(spec.shape)
    loop = shared_loop(dump_scenario(shipped), spec.policy, record=True)  # built once per worker and shape
    duration = spec.max_steps * shipped.control.policy_period
    scenario = dataclasses.replace(shipped, random_seed=spec.seed, duration=duration)  # as recorded: what ran

    def configure(root_context):
        if spec.policy == "heuristic":
            loop.policy.set_belief_error(root_context, spec.belief_error)

    final, partial = Path(folder) / spec.file, Path(folder) / (spec.file + ".partial")
    start = time.perf_counter()
    with McapSink(partial, scenario, overwrite=True) as sink:
        result = run_episode(loop, spec.seed, duration, sink=sink, configure=configure)
    os.replace(partial, final)
    return {
        "episode": spec.index,
        "file": spec.file,
        "shape": spec.shape,
        "seed": spec.seed,
        "policy": spec.policy,
        "belief_error": list(spec.belief_error),
        "steps": result.steps,
        "outcome": result.stage.name.lower(),
        "normalized_reward": round(result.normalized_reward, 5),
        "wall_s": round(time.perf_counter() - start, 2),
    }


def recorded_episode(spec: EpisodeSpec) -> tuple[dict, bytes]:
    """``record_episode`` in a temporary folder of the worker: (manifest row, the MCAP file's bytes); the
    row says on which Ray node it ran (``node``)."""
    import tempfile

    import ray

    with tempfile.TemporaryDirectory(prefix="vt-episode-") as folder:
        row = record_episode(spec, folder)
        # A Ray task's node; outside Ray (a plain process pool) asking would start a Ray instance.
        row["node"] = ray.get_runtime_context().get_node_id()[:12] if ray.is_initialized() else "local"
        return row, (Path(folder) / spec.file).read_bytes()


def collect(
    folder,
    episodes: int | None = None,
    states: int | None = None,
    workers: int | None = None,
    collection_seed: int = 0,
    shapes=SHAPES,
    random_share: float = 0.5,
    belief_error: float = 0.004,
    max_steps: int = 500,
    progress: bool = True,
    address: str | None = None,
) -> list[dict]:
    """Collects until ``episodes`` episodes or ``states`` policy steps are in the manifest, on ``workers``
    CPUs of this machine or of the Ray cluster at ``address`` (``vt_drake.cluster.connect``)."""
    if (episodes is None) == (states is None):
        raise ValueError("collect: give exactly one of episodes= or states=")
    if (episodes or 0) > MAX_EPISODES or (states or 0) > MAX_STATES:
        raise ValueError(
            f"collect: at most {MAX_EPISODES} episodes or {MAX_STATES} states (the paper's dataset is 100 000 states)"
        )
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for leftover in folder.glob("*.mcap.partial"):
        leftover.unlink()  # an interrupted episode: redone below
    rows = read_manifest(folder)
    done = {row["episode"] for row in rows}
    total = sum(row["steps"] for row in rows)
    cpus = connect(address, workers)
    plan = (episode_spec(i, collection_seed, list(shapes), random_share, belief_error, max_steps) for i in range(10**9))

    def enough(rows_count, state_count):
        return rows_count >= episodes if episodes is not None else state_count >= states

    submitted = []

    def specs():  # the next episodes while the finished and running ones are not enough
        for spec in plan:
            if spec.index in done:
                continue
            running = len(submitted) - (len(rows) - len(done))
            if enough(len(rows) + running, total + running * max_steps // 2):
                return
            submitted.append(spec.index)
            yield spec

    bar = tqdm(
        total=episodes if episodes is not None else states,
        initial=len(rows) if episodes is not None else total,
        unit="episode" if episodes is not None else "state",
        disable=not progress,
    )
    listed = set(done)
    with bar, open(folder / MANIFEST, "a") as manifest:
        for spec, (row, data) in run(recorded_episode, specs(), 2 * cpus):
            if spec.index in listed:
                continue  # never twice in the manifest
            partial = folder / (spec.file + ".partial")
            partial.write_bytes(data)
            os.replace(partial, folder / spec.file)
            manifest.write(json.dumps(row) + "\n")
            manifest.flush()
            os.fsync(manifest.fileno())
            listed.add(spec.index)
            rows.append(row)
            total += row["steps"]
            bar.update(1 if episodes is not None else row["steps"])
            bar.set_postfix(episodes=len(rows), states=total, refresh=False)
    return rows
