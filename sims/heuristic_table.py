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

import json
import time
from pathlib import Path

from tqdm import tqdm

from sims.cli import Parser, command, count_arg, non_negative_arg, positive_arg
from vt_drake.cluster import connect, run
from vt_drake.geometry import SHAPES
from vt_drake.heuristic_table import episode, table


def main(argv=None):
    parser = Parser(prog="vt-heuristic-table", description=__doc__)
    parser.add_argument("--episodes", type=count_arg, default=20, help="seeds 0..N-1 per shape")
    parser.add_argument("--clearance", type=positive_arg, default=0.002, help="m")
    parser.add_argument("--shapes", nargs="+", default=list(SHAPES), choices=SHAPES)
    parser.add_argument("--policy", default="heuristic")
    parser.add_argument(
        "--belief-error",
        type=non_negative_arg,
        default=0.0,
        help="m: error of the heuristic's hole centre (seeded direction)",
    )
    parser.add_argument(
        "--settle",
        type=non_negative_arg,
        default=1.0,
        help="s simulated after completion (the press at the bottom counts)",
    )
    parser.add_argument("--workers", type=count_arg, help="CPUs to use (default: all of this machine or the cluster)")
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
    done = {item[:2]: row for item, row in tqdm(run(episode, items, 2 * cpus), total=len(items), unit="episode")}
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


cli = command(main, "vt-heuristic-table")

if __name__ == "__main__":
    cli()
