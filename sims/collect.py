"""Collect the self-supervised dataset: ``vt-collect --out logs/dataset --states 100000``.

Episodes mix a random policy and the contact-making heuristic over the five
peg shapes (see vt_drake/dataset/collect.py); one MCAP file per episode and a
manifest. Rerun the same command to resume an interrupted collection. Episodes
run as Ray tasks: on this machine's cores, or with ``--address`` on a cluster
(the driver writes every file; no shared file system needed).
"""

from sims.cli import Parser, command, count_arg, seed_arg, share_arg
from vt_drake.dataset.collect import collect
from vt_drake.geometry import SHAPES


def main(argv=None):
    parser = Parser(prog="vt-collect", description=__doc__)
    parser.add_argument("--out", default="logs/dataset")
    target = parser.add_mutually_exclusive_group(required=True)
    target.add_argument("--episodes", type=count_arg)
    target.add_argument("--states", type=count_arg, help="policy steps (the paper: 100000)")
    parser.add_argument("--workers", type=count_arg, help="CPUs to use (default: all of this machine or the cluster)")
    parser.add_argument("--address", help="a running Ray cluster (auto or HOST:PORT); default: a local instance")
    parser.add_argument("--seed", type=seed_arg, default=0, help="collection seed")
    parser.add_argument("--shapes", nargs="+", default=list(SHAPES), choices=SHAPES)
    parser.add_argument("--random-share", type=share_arg, default=0.5, help="share of random-policy episodes")
    parser.add_argument("--max-steps", type=count_arg, default=500)
    args = parser.parse_args(argv)
    rows = collect(
        args.out,
        args.episodes,
        args.states,
        args.workers,
        args.seed,
        args.shapes,
        args.random_share,
        max_steps=args.max_steps,
        address=args.address,
    )
    outcomes = {}
    for row in rows:
        outcomes[row["outcome"]] = outcomes.get(row["outcome"], 0) + 1
    print(f"{len(rows)} episodes, {sum(r['steps'] for r in rows)} states in {args.out}: {outcomes}")


cli = command(main, "vt-collect")

if __name__ == "__main__":
    cli()
