"""Train the multimodal representation: ``vt-train-repr --collection logs/dataset --preset quick``.

Presets (vt_drake/learning/train.py): ``quick`` (4 epochs, minutes on this CPU),
``cpu`` (10 epochs: what meets the targets here, about 35 min on 12k states) and
``paper`` (100k states, 20 epochs; for a GPU). ``--modalities`` picks the
ablation (full, no_vision, no_haptics, no_vision_no_haptics). Rerunning with
the same ``--out`` resumes from the last epoch.
"""

import dataclasses
import json

from sims.cli import Parser, add_config_arguments, command, count_arg, positive_arg, resolve_config, seed_arg
from vt_drake.dataset.training import NEGATIVES
from vt_drake.learning.model import PRESETS
from vt_drake.learning.train import TRAIN_PRESETS, TrainConfig, train


def main(argv=None):
    parser = Parser(prog="vt-train-repr", description=__doc__)
    parser.add_argument("--collection", default="logs/dataset")
    parser.add_argument("--preset", default="quick", choices=sorted(TRAIN_PRESETS))
    parser.add_argument("--modalities", default="full", choices=sorted(PRESETS))
    parser.add_argument("--out", help="default: logs/representation/<modalities>-<preset>")
    parser.add_argument("--epochs", type=count_arg)
    parser.add_argument("--lr", type=positive_arg)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--seed", type=seed_arg, default=0)
    parser.add_argument(
        "--negatives", default="shifted", choices=NEGATIVES, help="alignment negatives (both are evaluated)"
    )
    add_config_arguments(parser)
    args = parser.parse_args(argv)
    preset = TRAIN_PRESETS[args.preset]
    config = dataclasses.replace(
        preset,
        collection=args.collection,
        out=args.out or f"logs/representation/{args.modalities}-{args.preset}",
        model=dataclasses.replace(preset.model, modalities=args.modalities),
        epochs=args.epochs or preset.epochs,
        lr=args.lr or preset.lr,
        device=args.device,
        seed=args.seed,
        negatives=args.negatives,
    )
    result = train(resolve_config(TrainConfig, config, args))
    print(json.dumps(result, indent=1))


cli = command(main, "vt-train-repr")

if __name__ == "__main__":
    cli()
