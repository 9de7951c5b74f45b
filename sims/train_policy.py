"""Train a TRPO policy on the frozen representation: ``vt-train-policy --preset small --representation R.pt``.

A preset sets the budget; ``--episodes``, ``--max-steps``, ``--eval-every``,
``--eval-trials``, ``--n-steps`` and ``--envs`` override its fields
(``vt_drake.rl.trpo.TrpoConfig``), and ``config.json`` in ``--out`` records what ran.
"""

import argparse
import dataclasses

from vt_drake.rl.trpo import TRPO_PRESETS, train_policy

BUDGET_FIELDS = ("episodes", "max_steps", "eval_every", "eval_trials", "n_steps", "envs")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="small", choices=sorted(TRPO_PRESETS))
    parser.add_argument("--representation", required=True, help="representation checkpoint (vt-train-repr's last.pt)")
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--out", default="logs/policy")
    parser.add_argument("--seed", type=int, default=0)
    for name in BUDGET_FIELDS:
        parser.add_argument("--" + name.replace("_", "-"), type=int, help="default: the preset's")
    args = parser.parse_args(argv)
    overrides = {name: getattr(args, name) for name in BUDGET_FIELDS if getattr(args, name) is not None}
    config = dataclasses.replace(
        TRPO_PRESETS[args.preset],
        representation=args.representation,
        scenario=args.scenario,
        out=args.out,
        seed=args.seed,
        **overrides,
    )
    curve = train_policy(config)
    if curve:
        print(curve[-1])


if __name__ == "__main__":
    main()
