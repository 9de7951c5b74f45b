"""Train the multimodal representation: ``vt-train-repr --collection logs/dataset --preset quick``.

Presets (vt_drake/learning/train.py): ``quick`` (4 epochs, minutes on this CPU),
``cpu`` (10 epochs: what meets the targets here, about 35 min on 12k states) and
``paper`` (100k states, 20 epochs; for a GPU). ``--model.modalities`` picks the
ablation (full, no_vision, no_haptics, no_vision_no_haptics). Every setting of
``TrainConfig`` has its flag (``--epochs``, ``--lr``, ...; docs/reference-generated.md).
Rerunning with the same ``--out`` resumes from the last epoch.
"""

import dataclasses
import json

from sims.cli import Parser, add_config_arguments, command, resolve_config
from vt_drake.learning.train import TRAIN_PRESETS, TrainConfig, train


def main(argv=None):
    parser = Parser(prog="vt-train-repr", description=__doc__)
    parser.add_argument("--preset", default="quick", choices=sorted(TRAIN_PRESETS))
    add_config_arguments(parser, TrainConfig)
    args = parser.parse_args(argv)
    # The default out, logs/representation/<modalities>-<preset>, follows the settings: "" until then.
    config = resolve_config(TrainConfig, dataclasses.replace(TRAIN_PRESETS[args.preset], out=""), args)
    if not config.out:
        config = dataclasses.replace(config, out=f"logs/representation/{config.model.modalities}-{args.preset}")
    result = train(config)
    print(json.dumps(result, indent=1))


cli = command(main, "vt-train-repr")

if __name__ == "__main__":
    cli()
