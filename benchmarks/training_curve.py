"""A TRPO run's learning curve from its own training episodes, in blocks, one column a run.

  python benchmarks/training_curve.py logs/rl/RUN [logs/rl/OTHER ...] --block 50

Reads each run's training_episodes.csv (every training episode's outcome, steps and normalised reward,
as TRPO saw it: the policy sampling its actions on the training scenario) and its progress.json (wall
time), and prints a markdown table: per block of episodes, the env steps so far and each run's completed
and stopped counts and mean normalised reward. Runs with the same ``seed`` draw the same training
episodes (rl.env.EpisodeSeeds), so their columns pair episode by episode.
"""

import argparse
import csv
import json
from pathlib import Path

import numpy as np


def blocks(folder: Path, size: int) -> list[dict]:
    with open(folder / "training_episodes.csv") as f:
        rows = list(csv.DictReader(f))
    steps = np.cumsum([int(row["steps"]) for row in rows])
    out = []
    for first in range(0, len(rows) - size + 1, size):
        block = rows[first : first + size]
        out.append(
            {
                "episodes": f"{first + 1}-{first + size}",
                "env_steps": int(steps[first + size - 1]),
                "completed": sum(row["outcome"] == "completed" for row in block),
                "stopped": sum(row["outcome"] == "stopped" for row in block),
                "reward": float(np.mean([float(row["normalized_reward"]) for row in block])),
            }
        )
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--block", type=int, default=50, help="training episodes a row")
    args = parser.parse_args()
    curves = [blocks(run, args.block) for run in args.runs]
    header = "| episodes | env steps (first run) | " + " | ".join(run.name for run in args.runs) + " |"
    print(header)
    print("|" + "---|" * (2 + len(args.runs)))
    for index in range(max(len(curve) for curve in curves)):
        first = next(curve[index] for curve in curves if index < len(curve))
        cells = [
            f"{c[index]['completed']}/{args.block}, {c[index]['stopped']} stopped, {c[index]['reward']:.3f}"
            if index < len(c)
            else ""
            for c in curves
        ]
        print(f"| {first['episodes']} | {first['env_steps']} | " + " | ".join(cells) + " |")
    for run in args.runs:
        progress = json.loads((run / "progress.json").read_text())
        print(f"{run.name}: {progress['episodes']} episodes in {progress['seconds'] / 60:.0f} min")


if __name__ == "__main__":
    main()
