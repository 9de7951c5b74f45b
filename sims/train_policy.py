"""Train a TRPO policy: ``vt-train-policy --preset zoo --representation R.pt --out logs/policy``.

A preset sets the budget and hyperparameters (``vt_drake/presets.yaml``); a flag
per setting of ``TrpoConfig`` (``--episodes``, ``--reward KEY=VALUE ...``; see
docs/reference-generated.md), ``--config FILE`` and ``--set KEY=VALUE`` change
them, and ``config.json`` in ``--out`` records what ran. ``--observation state`` trains the privileged-state oracle (no
representation, no rendering). Rerunning the same command resumes a stopped
run; ``--max-minutes`` ends a stage after the first evaluation past that time (or, while
cloning, after the first DAgger round past it: the rounds so far are saved).
``--demonstrations N`` clones the policy from N episodes of the scripted heuristic before TRPO
(``vt_drake.rl.demonstrations``; a departure from the paper, which starts from scratch).
"""

import dataclasses

from sims.cli import Parser, add_config_arguments, command, non_negative_arg, resolve_config
from vt_drake.rl.trpo import TRPO_PRESETS, TrpoConfig, train_policy


def main(argv=None):
    parser = Parser(prog="vt-train-policy", description=__doc__)
    parser.add_argument("--preset", default="small", choices=sorted(TRPO_PRESETS))
    parser.add_argument(
        "--max-minutes",
        type=non_negative_arg,
        help="end this stage after the first evaluation (or DAgger round) past it",
    )
    add_config_arguments(parser, TrpoConfig)
    args = parser.parse_args(argv)
    # This command's one default apart from the preset's: no representation unless one is given.
    config = resolve_config(TrpoConfig, dataclasses.replace(TRPO_PRESETS[args.preset], representation=None), args)
    if (config.observation == "state") != (config.representation is None):
        parser.error("--representation is needed for a representation observation, and only for one")
    curve = train_policy(config, max_minutes=args.max_minutes)
    if curve:
        print(curve[-1])


cli = command(main, "vt-train-policy")

if __name__ == "__main__":
    cli()
