"""Wall time to a trained Full policy on this machine's cores, and its held-out outcome beside the ablation's.

  python benchmarks/bench_policy_training.py [--workers 2] [--out logs/bench-policy-training]

Runs the shipped Full recipe as a user does (``vt-train-policy --config
results/safety/ablation/full-seed0/policy/config.json --demonstration-workers N``: the DAgger clone,
50 heuristic demonstrations and 5 rounds of 50 on the 1 mm hole) and times the command; then evaluates
the trained policy as the ablation does (``vt-evaluate``, its 50 held-out seeds from 2 000 000, 500
steps, mean action, at the scenario's 2 mm hole) and prints its completed share with its 95 % Wilson
interval beside the Full row of the ablation (three training seeds pooled, ``ablation.csv``). Target:
<= 30 min of training at the same outcome (the interval overlapping the ablation's). The evaluation is
timed apart: it is not part of training.
"""

import argparse
import csv
import json
import subprocess
import sys
import time
from pathlib import Path

from vt_drake.rl.evaluation import wilson_interval

RECIPE = Path("results/safety/ablation/full-seed0/policy/config.json")
ABLATION = Path("results/safety/ablation/ablation.csv")


def timed(command: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=True)
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--workers", type=int, default=2, help="demonstration workers (Ray tasks)")
    parser.add_argument("--episodes", type=int, default=50, help="held-out episodes")
    parser.add_argument("--out", type=Path, default=Path("logs/bench-policy-training"))
    args = parser.parse_args()
    bin_dir = Path(sys.executable).parent
    train = [str(bin_dir / "vt-train-policy"), "--config", str(RECIPE), "--out", str(args.out)]
    train_s = timed([*train, "--demonstration-workers", str(args.workers)])
    evaluate = [str(bin_dir / "vt-evaluate"), "--policy", str(args.out / "policy.pt"), "--seed", "2000000"]
    evaluate_s = timed([*evaluate, "--episodes", str(args.episodes), "--max-steps", "500"])
    result = json.loads((args.out / f"policy.evaluation-mean-{args.episodes}.json").read_text())
    outcomes = [episode["outcome"] for episode in result["per_episode"]]
    completed, stopped = outcomes.count("completed"), outcomes.count("stopped")
    low, high = wilson_interval(completed, len(outcomes))
    with ABLATION.open() as file:
        full = next(r for r in csv.DictReader(file) if r["modalities"] == "full" and r["clearance_mm"] == "2.0")
    print(f"training: {train_s:.0f} s ({train_s / 60:.1f} min; target <= 30 min), {args.workers} workers")
    share = f"{completed}/{len(outcomes)} completed ({low:.0%}-{high:.0%})"
    print(f"held out ({evaluate_s:.0f} s): {share}, {stopped} stopped")
    print(
        f"ablation Full, seeds {full['sets_completed']} pooled: {float(full['completed']):.0%} "
        f"({float(full['completed_l']):.0%}-{float(full['completed_h']):.0%}) of {full['episodes']}"
    )
    overlap = low <= float(full["completed_h"]) and float(full["completed_l"]) <= high
    print(f"same outcome (intervals overlap): {'yes' if overlap else 'no'}")


if __name__ == "__main__":
    main()
