"""The modality ablation: ``vt-ablation --collection logs/dataset --preset cpu --max-minutes 110``.

Trains a representation and a TRPO policy for each of Full, No vision, No
haptics and No vision No haptics under one budget, and the privileged-state
oracle's policy (row ``state``); evaluates each final policy on the same
seeded episodes, and writes ``ablation.csv``, ``training_curves.png`` and
``outcomes.png`` to ``--out``. Presets: ``small`` (a smoke run), ``cpu``
(the shipped results' settings), ``paper`` (spec.md section 5's), ``safety``
(under the protective stop: every row cloned with the shipped policy's recipe,
training seeds per row, three held-out seed sets at 2 and 1 mm; rows
``locator`` and the oracle too). Rerunning
the same command resumes, mid-policy included; ``--max-minutes`` ends a stage
(about two hours fit a session). Every setting of ``AblationConfig`` has its flag, a
nested one dotted: ``--representation.epochs``, ``--policy.episodes`` and
``--policy.max-steps`` change the budget for every row alike.
The ``cpu`` preset's policies read ``representation_located``: every trained row's
representation gets the hole locator of ``--locator`` (default: the shipped
Full representation's) attached, masked by the row's modalities; a row given
with ``--representations ROW=CHECKPOINT`` must carry its own.
Each row is a Ray task of ``--policy.envs`` CPUs, all rows at once as far as the CPUs
(of this machine, or of the cluster at ``--address``) go; ``stages.csv`` says
how long each stage took, on which node, and the worker's peak memory.
"""

import dataclasses
import time

from sims.cli import Parser, add_config_arguments, command, non_negative_arg, resolve_config, seed_arg
from vt_drake.experiments.ablation import ABLATION_PRESETS, AblationConfig, run_ablation
from vt_drake.experiments.figures import outcome_columns


def main(argv=None):
    parser = Parser(prog="vt-ablation", description=__doc__)
    parser.add_argument("--preset", default="small", choices=sorted(ABLATION_PRESETS))
    parser.add_argument(
        "--max-minutes", type=non_negative_arg, help="end this stage: each row's policy stops that long after the start"
    )
    parser.add_argument("--address", help="a running Ray cluster (auto or HOST:PORT); default: a local instance")
    parser.add_argument("--seeds", type=seed_arg, nargs="+", help="training seeds of every row run (the setting seeds)")
    add_config_arguments(parser, AblationConfig, skip=("seeds",))
    args = parser.parse_args(argv)
    config = resolve_config(AblationConfig, ABLATION_PRESETS[args.preset], args)
    if args.seeds is not None:
        config = dataclasses.replace(config, seeds={row: args.seeds for row in config.modalities})
    began = time.perf_counter()
    lines = run_ablation(config, max_minutes=args.max_minutes, address=args.address)
    outcomes = outcome_columns(lines)
    paper = "episodes_to_50" in (lines[0] if lines else {})
    extra = ["to 50 %", "to 80 %"] if paper else ["seed", "mm", "peak N"]
    print(f"{'ablation':<22}" + "".join(f"{k:>11}" for k in ["reward", *outcomes, *extra]))
    for line in lines:
        if paper:
            tail = [f"{'never' if line[k] is None else int(line[k]):>11}" for k in ("episodes_to_50", "episodes_to_80")]
        else:
            tail = [
                f"{line['seed']:>11}",
                f"{line['clearance_mm']:>11g}",
                f"{line['peak_contact_force_median']:>11.0f}",
            ]
        print(
            f"{line['modalities']:<22}{line['normalized_reward_mean']:>11.3f}"
            + "".join(f"{line.get(k, 0.0):>11.0%}" for k in outcomes)
            + "".join(tail)
        )
    minutes = (time.perf_counter() - began) / 60
    print(f"-> {config.out}/ablation.csv, outcomes.png ({minutes:.0f} min; rerun the same command to continue)")


cli = command(main, "vt-ablation")

if __name__ == "__main__":
    cli()
