"""Generalisation and transfer over peg shapes and clearances: ``vt-transfer --preset cpu --max-minutes 110``.

Trains a representation and a policy for the source shape (default the
paper's triangular peg) and for each target shape, a policy for each target on
the source's frozen representation, and evaluates every policy, mean action,
on the same seeded episodes of each target at each clearance: the table
``transfer.csv`` (trained / policy transfer / representation transfer, with
the outcome shares, contact forces, budget and wall time) and ``transfer.png``
in ``--out`` (vt_drake/experiments/transfer.py). Shapes without ``--collections
SHAPE=FOLDER`` are collected first (``vt-collect``'s 12k states of the shape);
``--representations SHAPE=CHECKPOINT`` gives a shape's trained representation
(with a hole locator); each shape's representation carries a hole locator
trained on that shape's renders unless ``--locators SHAPE=CHECKPOINT`` gives
one (the preset gives the square's: the shipped one). Rerunning the same command resumes; ``--max-minutes``
ends a stage (no stage starts after it; a policy stops there and continues).
"""

import time

from sims.cli import Parser, add_config_arguments, command, non_negative_arg, resolve_config
from vt_drake.experiments.figures import outcome_columns
from vt_drake.experiments.transfer import TRANSFER_PRESETS, TransferConfig, run_transfer


def main(argv=None):
    parser = Parser(prog="vt-transfer", description=__doc__)
    parser.add_argument("--preset", default="cpu", choices=sorted(TRANSFER_PRESETS))
    parser.add_argument("--max-minutes", type=non_negative_arg, help="end this stage: no stage starts after that long")
    parser.add_argument("--address", help="a running Ray cluster (auto or HOST:PORT); default: a local instance")
    add_config_arguments(parser, TransferConfig)
    args = parser.parse_args(argv)
    config = resolve_config(TransferConfig, TRANSFER_PRESETS[args.preset], args)

    began = time.perf_counter()
    rows = run_transfer(config, max_minutes=args.max_minutes, address=args.address)
    outcomes = outcome_columns(rows)
    print(f"{'mode':<25}{'shape':<12}{'mm':>5}" + "".join(f"{k:>11}" for k in ["reward", *outcomes]))
    for row in rows:
        print(
            f"{row['mode']:<25}{row['shape']:<12}{row['clearance_mm']:>5g}{row['normalized_reward_mean']:>11.3f}"
            + "".join(f"{row.get(k, 0.0):>11.0%}" for k in outcomes)
        )
    print(f"-> {config.out}/transfer.csv, transfer.png ({(time.perf_counter() - began) / 60:.0f} min)")


cli = command(main, "vt-transfer")

if __name__ == "__main__":
    cli()
