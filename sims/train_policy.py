"""Train a TRPO policy on the frozen representation: ``vt-train-policy --preset small --representation R.pt``."""

import argparse
import dataclasses

from vt_drake.rl.trpo import TRPO_PRESETS, train_policy


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--preset", default="small", choices=sorted(TRPO_PRESETS))
    parser.add_argument("--representation", required=True, help="representation checkpoint (vt-train-repr's last.pt)")
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--out", default="logs/policy")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    config = dataclasses.replace(
        TRPO_PRESETS[args.preset],
        representation=args.representation,
        scenario=args.scenario,
        out=args.out,
        seed=args.seed,
    )
    curve = train_policy(config)
    if curve:
        print(curve[-1])


if __name__ == "__main__":
    main()
