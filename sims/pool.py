"""Pool a table row over its training seeds: ``vt-pool --out ROW.json RUN.json [RUN.json ...]``.

Each RUN.json is one training seed's ``vt-evaluate`` output (``-pooled.json`` of its seed sets, or one
set's JSON). Writes and prints ``rl.evaluation.pool_training_seeds``: every episode pooled, each outcome's
share with its 95 % Wilson interval over episodes, and each training seed's rate with the seeds' mean
and its 95 % t-interval over training seeds (the spread from one training to the next, which the
interval over episodes does not carry). The runs must share their evaluation: the same hold, steps,
clearance, scenario, seed sets and action mode (else the error names what differs).
"""

import json
from pathlib import Path

from sims.cli import Parser, command
from vt_drake.rl.evaluation import pool_training_seeds

SHARED = ("scenario", "clearance", "max_steps", "hold", "episodes", "stochastic", "perturb", "protocol")


def _load(path: str) -> dict:
    try:
        data = json.loads(Path(path).read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not an evaluation JSON ({error})") from None
    if not isinstance(data, dict) or "per_episode" not in data or "args" not in data:
        raise ValueError(f"{path}: not a vt-evaluate output (no per_episode or args)")
    return data


def _settings(data: dict) -> dict:
    """What must agree between the files of a row (before the protocol, a completion was held 1 s and the
    args name no hold)."""
    return {key: data["args"].get(key, 1.0 if key == "hold" else None) for key in SHARED}


def main(argv=None):
    parser = Parser(prog="vt-pool", description=__doc__)
    parser.add_argument("runs", nargs="+", help="one training seed's evaluation JSON each (FILE[,FILE...]: its sets)")
    parser.add_argument("--out", required=True, help="the row's JSON")
    args = parser.parse_args(argv)
    if Path(args.out).suffix != ".json":
        raise ValueError(f"--out {args.out}: expected a .json file")
    runs = {run: [_load(path) for path in run.split(",")] for run in args.runs}
    first = args.runs[0]
    reference = _settings(runs[first][0])
    seeds = {run: sorted(e["seed"] for data in files for e in data["per_episode"]) for run, files in runs.items()}
    for run, files in runs.items():
        for data in files:
            differ = [key for key, value in _settings(data).items() if value != reference[key]]
            if differ:
                raise ValueError(f"{run} and {first} differ in {', '.join(differ)}: not one row's evaluation")
        if seeds[run] != seeds[first]:
            raise ValueError(f"{run} and {first} were evaluated on different seeds: not one row's evaluation")
    row = pool_training_seeds(runs)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"args": {**vars(args), "evaluation": reference}, **row}, indent=1))
    n, seeds = row["episodes"], row["training_seeds"]
    for outcome in ("completed", "stopped"):
        lo, hi = row[f"{outcome}_interval"]
        over = seeds[outcome]
        t = (
            ""
            if over["t_interval"] is None
            else f", over seeds {over['t_interval'][0]:.0%}-{over['t_interval'][1]:.0%}"
        )
        each = ", ".join(f"{s[outcome]:.0%}" for s in seeds["seeds"].values())
        print(
            f"{outcome}: {round(row[outcome] * n)}/{n} ({row[outcome]:.0%}; over episodes {lo:.0%}-{hi:.0%}); "
            f"training seeds {each}: mean {over['mean']:.0%}{t}"
        )
    print(
        f"peak contact force median {row['peak_contact_force_median']:.0f} N, max {row['peak_contact_force_max']:.0f} N"
    )
    print(f"-> {args.out}")


cli = command(main, "vt-pool")

if __name__ == "__main__":
    cli()
