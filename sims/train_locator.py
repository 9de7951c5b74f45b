"""Train the hole locator and attach it to a representation: ``vt-train-locator --representation R.pt --out DIR``.

Renders ``--samples`` render-only images of random box and arm poses
(``vt_drake.dataset.renders``, Ray tasks on this machine's cores), trains the
spatial-softmax locator on the plant's truth of the hole's place
(``vt_drake.learning.locator``, a departure from the paper: docs/policy.md),
and writes ``DIR/representation.pt`` (the representation with the locator,
what ``vt-train-policy --observation representation_located`` reads) and
``DIR/locator.json`` (held-out errors beside the train mean's).

``vt-train-locator --check CHECKPOINT --scenario triangular --test 300`` trains
nothing: it measures a trained locator on ``--test`` renders of the scenario
(seeds 90 000 000 on, after any training's) and prints its errors and bias.
"""

import json

from sims.cli import Parser, add_config_arguments, command, resolve_config
from vt_drake.learning.locator_training import LocatorTrainConfig, check_locator, train_locator

CHECK_SEED = 9 * 10**7  # --check's first render seed: after the training seeds of any --seed below 9


def main(argv=None):
    parser = Parser(prog="vt-train-locator", description=__doc__)
    parser.add_argument("--check", metavar="CHECKPOINT", help="measure this locator on --scenario; train nothing")
    add_config_arguments(parser, LocatorTrainConfig)
    args = parser.parse_args(argv)
    config = resolve_config(LocatorTrainConfig, LocatorTrainConfig(), args)
    if args.check:
        errors = check_locator(args.check, config.scenario, config.test, CHECK_SEED, config.tip_low, config.tip_high)
        print(json.dumps(errors, indent=1))
        return
    metrics = train_locator(config)
    print(json.dumps({k: metrics[k] for k in ("test", "test_train_mean_baseline", "samples")}, indent=1))


cli = command(main, "vt-train-locator")

if __name__ == "__main__":
    cli()
