"""Outcome table of the heuristic policy: shapes × seeded episodes (README's tables).

``vt-heuristic-table --episodes 20 --clearance 0.002 [--belief-error 0.0025] [--address auto]``
prints a Markdown table (shape × completed / inserted / touched / failed, mean
steps, and what it took: the peak net contact force on the peg from the plant's
contact results, median and max over the episodes, and the share of 200 Hz
torque commands scaled at an effort limit) and writes it with the per-episode
rows to ``--out``. Each episode runs until ``--settle`` s after its completion
(default 1 s: the press at the bottom counts in the forces; mean steps are the
steps to completion). ``--belief-error`` offsets the hole centre the heuristic
believes in by that distance, in a direction drawn from the episode's seed, so
it lands on the rim and must search. Each episode is a Ray task (``vt_drake.cluster``).
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vt_drake.closed_loop import run_episode, shared_loop
from vt_drake.cluster import connect, run
from vt_drake.geometry import SHAPES
from vt_drake.scenario import dump_scenario, load_scenario
from vt_drake.systems.task_reward import Stage


def belief_offset(seed: int, distance: float) -> np.ndarray:
    """The heuristic's error of the believed hole centre (m, H's xy): ``distance`` in a seeded direction."""
    angle = np.random.default_rng([seed, 7]).uniform(0.0, 2.0 * np.pi)
    return distance * np.array([np.cos(angle), np.sin(angle)])


def _run_episode(item: tuple) -> dict:
    """One seeded episode (a Ray task): item = (shape, seed, clearance, policy, belief error, settle)."""
    shape, seed, clearance, policy, belief_error, settle = item
    scenario = load_scenario(shape)
    scenario = dataclasses.replace(scenario, peg=dataclasses.replace(scenario.peg, clearance=clearance))
    start = time.perf_counter()
    if belief_error and policy != "heuristic":
        raise ValueError(f"--belief-error applies to the heuristic policy, not {policy!r}")
    loop = shared_loop(dump_scenario(scenario), policy)  # built once per worker, shape and policy

    def configure(root_context):
        if policy == "heuristic":
            loop.policy.set_belief_error(root_context, belief_offset(seed, belief_error))

    result = run_episode(loop, seed, scenario.duration, settle=settle, configure=configure)
    period = scenario.control.policy_period
    return {
        "shape": shape,
        "seed": seed,
        "stage": result.stage.name.lower(),
        "steps": result.steps if result.completion_time is None else round(result.completion_time / period),
        "normalized_reward": round(result.normalized_reward, 4),
        "peak_contact_force": round(result.peak_contact_force, 2),
        "saturation_share": round(result.saturation_share, 5),
        "simulated_s": round(result.final_time, 3),
        "wall_s": round(time.perf_counter() - start, 2),
    }


def table(rows: list[dict], shapes) -> str:
    stages = [s.name.lower() for s in reversed(Stage)]
    extra = ["mean steps", "peak force median (N)", "peak force max (N)", "saturated samples"]
    lines = ["| shape | " + " | ".join(stages + extra) + " |", "|---" * (len(stages) + len(extra) + 1) + "|"]
    for shape in shapes:
        mine = [r for r in rows if r["shape"] == shape]
        counts = [sum(r["stage"] == s for r in mine) for s in stages]
        peaks = [r["peak_contact_force"] for r in mine]
        steps = sum(r["steps"] for r in mine)
        saturated = sum(r["saturation_share"] * r["simulated_s"] for r in mine) / sum(r["simulated_s"] for r in mine)
        lines.append(
            f"| {shape} | "
            + " | ".join(f"{c}/{len(mine)}" for c in counts)
            + f" | {steps / len(mine):.0f} | {np.median(peaks):.0f} | {max(peaks):.0f} | {100 * saturated:.2f} % |"
        )
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20, help="seeds 0..N-1 per shape")
    parser.add_argument("--clearance", type=float, default=0.002, help="m")
    parser.add_argument("--shapes", nargs="+", default=list(SHAPES), choices=SHAPES)
    parser.add_argument("--policy", default="heuristic")
    parser.add_argument(
        "--belief-error", type=float, default=0.0, help="m: error of the heuristic's hole centre (seeded direction)"
    )
    parser.add_argument(
        "--settle", type=float, default=1.0, help="s simulated after completion (the press at the bottom counts)"
    )
    parser.add_argument("--workers", type=int, help="CPUs to use (default: all of this machine or the cluster)")
    parser.add_argument("--address", help="a running Ray cluster (auto or HOST:PORT); default: a local instance")
    parser.add_argument("--out", default="logs/heuristic_table.json")
    args = parser.parse_args(argv)

    cpus = connect(args.address, args.workers)
    start = time.perf_counter()
    items = [
        (shape, seed, args.clearance, args.policy, args.belief_error, args.settle)
        for shape in args.shapes
        for seed in range(args.episodes)
    ]
    done = {item[:2]: row for item, row in tqdm(run(_run_episode, items, 2 * cpus), total=len(items), unit="episode")}
    rows = [done[item[:2]] for item in items]
    text = table(rows, args.shapes)
    print(
        f"policy {args.policy}, clearance {args.clearance * 1000:g} mm, belief error {args.belief_error * 1000:g} mm, "
        f"{args.episodes} episodes per shape, settle {args.settle:g} s, "
        f"at most 500 policy steps each ({time.perf_counter() - start:.0f} s wall)"
    )
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"args": vars(args), "table": text, "episodes": rows}, indent=1))


if __name__ == "__main__":
    main()
