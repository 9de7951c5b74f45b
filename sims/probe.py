"""Probe a representation: ``vt-probe --collection logs/square --representation R.pt --out DIR``.

``--positions 30 100 300`` fits the hole probes again on that many training episodes (box
positions) as well. Fits linear probes from z (and from proprio alone, and z beside proprio) to the
tip's position in the hole frame and to contact, on the collection's train
split, and prints their test errors against the trivial baselines
(``vt_drake.learning.probe``). Writes ``DIR/probe.json`` and adds it as
``probe`` to ``DIR/metrics.json`` when that exists (vt-train-repr's output).
"""

import json
from pathlib import Path

from sims.cli import Parser, command, count_arg
from vt_drake.learning.probe import run_probe


def main(argv=None):
    parser = Parser(prog="vt-probe", description=__doc__)
    parser.add_argument("--collection", required=True)
    parser.add_argument("--representation", required=True)
    parser.add_argument("--out", required=True, help="folder for probe.json (and metrics.json to extend)")
    parser.add_argument(
        "--positions", type=count_arg, nargs="*", default=[], help="also fit on this many training episodes"
    )
    args = parser.parse_args(argv)
    result = run_probe(args.collection, args.representation, args.positions)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "probe.json").write_text(json.dumps(result, indent=1))
    metrics = out / "metrics.json"
    if metrics.exists():
        metrics.write_text(json.dumps({**json.loads(metrics.read_text()), "probe": result}, indent=1))
    for name, errors in result["tip_in_hole"].items():
        rmse = ", ".join(f"{v:.1f}" for v in errors["rmse_mm"])
        print(f"p_HE from {name:<10} RMSE x,y,z [{rmse}] mm, xy median {errors['xy_median_mm']:.1f} mm")
    for name, errors in result["hole"].items():
        print(f"p_WH from {name:<10} xy median {errors['xy_median_mm']:.1f} mm, 90th pct {errors['xy_p90_mm']:.1f} mm")
    for name, scores in result["contact"].items():
        print(f"contact from {name:<10} accuracy {scores['accuracy']:.3f}  F1 {scores['f1']:.3f}")
    for row in result["positions"]:
        print(
            f"{row['positions']} positions ({row['samples']} samples): xy median (mm)",
            {k: round(v, 1) for k, v in row.items() if k not in ("positions", "samples")},
        )
    print(f"-> {out / 'probe.json'}")


cli = command(main, "vt-probe")

if __name__ == "__main__":
    cli()
