"""Choosing H of the predictive contact objective: what persistence and proprioception alone score.

  python benchmarks/contact_horizon.py --collection logs/square-400 --horizons 1 2 3 5 8 12 \\
      --out results/contact_horizon

For each H, on the collection's test split (its cache's split, seed 0): the share of defined samples
with contact within H steps, persistence's F1 over all of them (contact now -> contact within H),
and on the onsets (not in contact now) the positives and the onset F1 / accuracy of the
proprioception-only baselines (``learning.contact_baselines``: logistic regression and an MLP on the
tip's proprio and the next H actions, validation-chosen thresholds). An H is worth learning where
persistence is weak and the baselines leave room (the hole issue's target: the model's onset F1
≥ the strongest baseline's + 0.1). ``--out`` writes ``horizons.csv`` and ``horizons.md``.
"""

import argparse
from pathlib import Path

from vt_drake.learning.contact_baselines import contact_baselines, f1_score, horizon_samples
from vt_drake.reporting import write_csv


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--collection", default="logs/dataset")
    parser.add_argument("--horizons", type=int, nargs="+", default=[1, 2, 3, 5, 8, 12])
    parser.add_argument("--out", help="folder for horizons.csv and horizons.md")
    args = parser.parse_args()
    rows = []
    for horizon in args.horizons:
        test = horizon_samples(args.collection, horizon)["test"]
        baselines = contact_baselines(args.collection, horizon)["test"]
        row = {
            "horizon": horizon,
            "samples": len(test["label"]),
            "positive_share": float(test["label"].mean()),
            "persistence_f1": f1_score(test["now"], test["label"]),
            "onset_samples": baselines["persistence"]["onset_samples"],
            "onset_positives": baselines["persistence"]["onset_positives"],
            "persistence_onset_accuracy": baselines["persistence"]["onset_accuracy"],
        }
        for kind in ("logistic", "mlp"):
            row[f"{kind}_onset_f1"] = baselines[kind]["onset_f1"]
            row[f"{kind}_onset_accuracy"] = baselines[kind]["onset_accuracy"]
        rows.append(row)
        print(", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()), flush=True)
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(out / "horizons.csv", rows)
        header = (
            "| H | persistence F1 (all) | onsets (positives) | persistence acc. | logistic F1 / acc. | MLP F1 / acc. |"
        )
        lines = [header, "|---|---|---|---|---|---|"]
        for r in rows:
            lines.append(
                f"| {r['horizon']} | {r['persistence_f1']:.3f} | {r['onset_samples']} ({r['onset_positives']}) "
                f"| {r['persistence_onset_accuracy']:.3f} "
                f"| {r['logistic_onset_f1']:.3f} / {r['logistic_onset_accuracy']:.3f} "
                f"| {r['mlp_onset_f1']:.3f} / {r['mlp_onset_accuracy']:.3f} |"
            )
        (out / "horizons.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
