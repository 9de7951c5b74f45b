"""Train the hole locator and attach it to a representation: ``vt-train-locator --representation R.pt --out DIR``.

Renders ``--samples`` render-only images of random box and arm poses
(``vt_drake.dataset.renders``, Ray tasks on this machine's cores), trains the
spatial-softmax locator on the plant's truth of the hole's place
(``vt_drake.learning.locator``, a departure from the paper: docs/policy.md),
and writes ``DIR/representation.pt`` (the representation with the locator,
what ``vt-train-policy --observation representation_located`` reads) and
``DIR/locator.json`` (held-out errors beside the train mean's).
"""

import argparse
import dataclasses
import json

from vt_drake.learning.locator import LocatorTrainConfig, train_locator


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    defaults = LocatorTrainConfig()
    parser.add_argument("--representation", default=defaults.representation)
    parser.add_argument("--scenario", default=defaults.scenario)
    parser.add_argument("--out", default=defaults.out)
    parser.add_argument("--samples", type=int, default=defaults.samples)
    parser.add_argument("--validation", type=int, default=defaults.validation)
    parser.add_argument("--test", type=int, default=defaults.test)
    parser.add_argument("--epochs", type=int, default=defaults.epochs)
    parser.add_argument("--seed", type=int, default=defaults.seed)
    args = parser.parse_args(argv)
    config = dataclasses.replace(defaults, **vars(args))
    metrics = train_locator(config)
    print(json.dumps({k: metrics[k] for k in ("test", "test_train_mean_baseline", "samples")}, indent=1))


if __name__ == "__main__":
    main()
