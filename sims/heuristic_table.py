"""Outcome table of the heuristic policy: shapes × seeded episodes (README's table).

``vt-heuristic-table --episodes 20 --clearance 0.002 --workers 2``
prints a Markdown table (shape × completed / inserted / touched / failed,
mean steps) and writes it with the per-episode rows to ``--out``.
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.geometry import SHAPES
from vt_drake.scenario import load_scenario
from vt_drake.systems.task_reward import Stage
from vt_drake.workers import process_pool


def _run_shape(shape: str, seeds: list[int], clearance: float, policy: str) -> list[dict]:
    scenario = load_scenario(shape)
    scenario = dataclasses.replace(scenario, peg=dataclasses.replace(scenario.peg, clearance=clearance))
    loop = build_closed_loop(scenario, policy)
    rows = []
    for seed in seeds:
        start = time.perf_counter()
        result = run_episode(loop, seed, scenario.duration)
        rows.append(
            {
                "shape": shape,
                "seed": seed,
                "stage": result.stage.name.lower(),
                "steps": result.steps,
                "normalized_reward": round(result.normalized_reward, 4),
                "wall_s": round(time.perf_counter() - start, 2),
            }
        )
    return rows


def table(rows: list[dict], shapes) -> str:
    stages = [s.name.lower() for s in reversed(Stage)]
    lines = ["| shape | " + " | ".join(stages) + " | mean steps |", "|---" * (len(stages) + 2) + "|"]
    for shape in shapes:
        mine = [r for r in rows if r["shape"] == shape]
        counts = [sum(r["stage"] == s for r in mine) for s in stages]
        mean_steps = sum(r["steps"] for r in mine) / len(mine)
        lines.append(f"| {shape} | " + " | ".join(f"{c}/{len(mine)}" for c in counts) + f" | {mean_steps:.0f} |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20, help="seeds 0..N-1 per shape")
    parser.add_argument("--clearance", type=float, default=0.002, help="m")
    parser.add_argument("--shapes", nargs="+", default=list(SHAPES), choices=SHAPES)
    parser.add_argument("--policy", default="heuristic")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="logs/heuristic_table.json")
    args = parser.parse_args(argv)

    seeds = list(range(args.episodes))
    start = time.perf_counter()
    with process_pool(args.workers) as pool:
        futures = [
            pool.submit(_run_shape, shape, seeds[i :: args.workers], args.clearance, args.policy)
            for shape in args.shapes
            for i in range(args.workers)
        ]
        rows = [row for future in futures for row in future.result()]
    text = table(rows, args.shapes)
    print(
        f"policy {args.policy}, clearance {args.clearance * 1000:g} mm, {args.episodes} episodes per shape, "
        f"at most 500 policy steps each ({time.perf_counter() - start:.0f} s wall)"
    )
    print(text)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"args": vars(args), "table": text, "episodes": rows}, indent=1))


if __name__ == "__main__":
    main()
