"""Parallel collection of episodes to MCAP, with a manifest that makes runs resumable.

Episode i of a collection is fully determined by (collection seed, i): its
peg shape, seed, and policy (the paper's mix: a random policy, and the
heuristic, which makes contact; its belief of the hole centre is off by up to
``belief_error`` so that it also slides and searches). Each episode is written
to ``ep_NNNNNN.mcap.partial`` and renamed when complete; only then is its row
appended to ``manifest.jsonl``. An interrupted run therefore resumes by
skipping the rows already there and redoing the rest, and a half-written file
never appears in the manifest.
"""

import dataclasses
import json
import os
import time
from concurrent.futures import FIRST_COMPLETED, wait
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vt_drake.geometry import SHAPES
from vt_drake.workers import process_pool

MANIFEST = "manifest.jsonl"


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


def episode_spec(index: int, collection_seed: int, shapes, random_share: float, belief_error: float, max_steps: int):
    """The deterministic plan of episode ``index``."""
    rng = np.random.default_rng([collection_seed, index])
    policy = "random" if rng.random() < random_share else "heuristic"
    error = tuple(rng.uniform(-belief_error, belief_error, 2).tolist()) if policy == "heuristic" else (0.0, 0.0)
    shape = shapes[int(rng.integers(len(shapes)))]
    return EpisodeSpec(index, shape, int(rng.integers(2**31)), policy, error, max_steps)


def record_episode(spec: EpisodeSpec, folder: str) -> dict:
    """Simulates and records one episode; returns its manifest row."""
    from vt_drake.closed_loop import build_closed_loop, run_episode
    from vt_drake.policies.heuristic import HeuristicPolicy
    from vt_drake.recording.recorder import McapSink
    from vt_drake.scenario import load_scenario

    scenario = load_scenario(spec.shape)
    duration = spec.max_steps * scenario.control.policy_period
    scenario = dataclasses.replace(scenario, random_seed=spec.seed, duration=duration)  # as recorded: what ran
    policy = HeuristicPolicy(scenario, spec.belief_error) if spec.policy == "heuristic" else "random"
    loop = build_closed_loop(scenario, policy, record=True)
    final, partial = Path(folder) / spec.file, Path(folder) / (spec.file + ".partial")
    start = time.perf_counter()
    with McapSink(partial, scenario, overwrite=True) as sink:
        result = run_episode(loop, spec.seed, duration, sink=sink)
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


def read_manifest(folder) -> list[dict]:
    path = Path(folder) / MANIFEST
    if not path.exists():
        return []
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as e:
                raise ValueError(f"{path}:{number}: not a JSON manifest row ({e})") from None
    return rows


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
) -> list[dict]:
    """Collects until ``episodes`` episodes or ``states`` policy steps are in the manifest."""
    if (episodes is None) == (states is None):
        raise ValueError("collect: give exactly one of episodes= or states=")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for leftover in folder.glob("*.mcap.partial"):
        leftover.unlink()  # an interrupted episode: redone below
    rows = read_manifest(folder)
    done = {row["episode"] for row in rows}
    total = sum(row["steps"] for row in rows)
    workers = workers or os.cpu_count() or 1
    plan = (episode_spec(i, collection_seed, list(shapes), random_share, belief_error, max_steps) for i in range(10**9))
    plan = (spec for spec in plan if spec.index not in done)

    def enough(rows_count, state_count):
        return rows_count >= episodes if episodes is not None else state_count >= states

    bar = tqdm(
        total=episodes if episodes is not None else states,
        initial=len(rows) if episodes is not None else total,
        unit="episode" if episodes is not None else "state",
        disable=not progress,
    )
    with bar, process_pool(workers) as pool, open(folder / MANIFEST, "a") as manifest:
        pending = set()
        while True:
            while (
                not enough(len(rows) + len(pending), total + len(pending) * max_steps // 2)
                and len(pending) < 2 * workers
            ):
                pending.add(pool.submit(record_episode, next(plan), str(folder)))
            if not pending:
                break
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                row = future.result()
                manifest.write(json.dumps(row) + "\n")
                manifest.flush()
                os.fsync(manifest.fileno())
                rows.append(row)
                total += row["steps"]
                bar.update(1 if episodes is not None else row["steps"])
                bar.set_postfix(episodes=len(rows), states=total, refresh=False)
    return rows
