"""What any predictor can score on the contact objective's onsets: the proprio baselines given more.

  python benchmarks/contact_onset_ceiling.py --collection logs/square-400 --horizons 1 2 3 \\
      --representation results/hole/representation-hole.pt --seeds 0 1 2 --out results/contact_horizon/ceiling

The hole issue's target for the predictive contact objective is the model's onset F1 ≥ the strongest
proprioception-only baseline's + 0.1 (``learning.contact_baselines``). This asks whether any input can
reach it: the same MLP (and its validation-chosen threshold), on the same onset samples, fitted on the
proprio and the next H actions alone, and on them beside

- ``truth``: the plant's true tip in the hole frame, p_HE (``probe.tip_in_hole``): an oracle that knows
  exactly where the box top and the hole are, what the objective is meant to make z learn;
- ``z``: the representation's z (``--representation``; ``probe.encode_all``);
- ``ft``: the whole F/T window the model reads (32 × 6).

If even the oracle stays within 0.1 of the proprio MLP, no representation can meet the target on this
collection: the onsets are as predictable from the robot's own state as from the plant's truth.
Each row is one (H, features, seed); ``--out`` writes ``ceiling.csv`` and ``ceiling.md`` (means over
seeds, with the spread), and below it where the onsets' positives are (all splits, the plant's truth):
how many have the tip within ``BAND`` above the box top, the share of positives among the onset samples
in that band, and the positives' median vertical speed.
"""

import argparse
from pathlib import Path

import numpy as np

from vt_drake.dataset.training import build_cache
from vt_drake.learning.checkpoint import load_checkpoint
from vt_drake.learning.contact_baselines import contact_baselines, onset_samples
from vt_drake.learning.probe import encode_all, tip_in_hole
from vt_drake.reporting import write_csv

BAND = 0.003  # m above the box top (p_HE z; H's origin is the hole's centre on the top face)


def band_statistics(collection, horizon: int, truth: np.ndarray) -> dict:
    """Where the onsets' positives are (all splits): in the band ``BAND`` above the box top, and how fast."""
    samples = onset_samples(collection, horizon, extra=truth)
    features = np.concatenate([part["features"] for part in samples.values()])
    label = np.concatenate([part["label"] for part in samples.values()])
    height, speed = features[:, -1], features[:, 9]  # p_HE z (the truth's last column); v_WE z (proprio)
    band = (height >= 0) & (height < BAND)
    return {
        "horizon": horizon,
        "positives": int(label.sum()),
        "positives_in_band": int((label & band).sum()),
        "band_positive_share": float(label[band].mean()),
        "positive_speed_median": float(np.median(speed[label])),
    }


def band_table(collection, horizons, truth) -> list[str]:
    """``band_statistics`` of each horizon as the lines of a markdown table."""
    lines = [
        f"| H | onset positives | with the tip 0-{1000 * BAND:.0f} mm above the box top | positive share there "
        "| positives' median v_z |",
        "|---|---|---|---|---|",
    ]
    for horizon in horizons:
        b = band_statistics(collection, horizon, truth)
        lines.append(
            f"| {horizon} | {b['positives']} | {b['positives_in_band']} | {b['band_positive_share']:.2f} "
            f"| {1000 * b['positive_speed_median']:.1f} mm/s |"
        )
    return lines


def extra_features(collection, representation) -> dict[str, np.ndarray | None]:
    """{name: (cache samples, k) features appended to the proprio, "none": the proprio alone}."""
    cache = build_cache(collection)
    extras = {
        "none": None,
        "truth": tip_in_hole(collection),
        "ft": np.load(cache / "ft.npy", mmap_mode="r").reshape(-1, 6 * 32),
    }
    if representation:
        extras["z"] = encode_all(load_checkpoint(representation)[0], collection)
    return extras


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--collection", default="logs/dataset")
    parser.add_argument("--horizons", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--representation", help="a representation checkpoint, for the z row")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--out", help="folder for ceiling.csv and ceiling.md")
    args = parser.parse_args()
    extras = extra_features(args.collection, args.representation)
    rows = []
    for horizon in args.horizons:
        for name, extra in extras.items():
            for seed in args.seeds:
                result = contact_baselines(args.collection, horizon, seed=seed, extra=extra, kinds=("mlp",))
                row = {"horizon": horizon, "features": name, "seed": seed}
                for split in ("val", "test"):
                    row[f"{split}_onset_f1"] = result[split]["mlp"]["onset_f1"]
                    row[f"{split}_onset_positives"] = result[split]["mlp"]["onset_positives"]
                rows.append(row)
                print(", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        write_csv(out / "ceiling.csv", rows)
        lines = [
            "| H | MLP on the proprio and actions + | val onset F1, mean (min-max) | test onset F1, mean (min-max) "
            "| test − none's |",
            "|---|---|---|---|---|",
        ]
        for horizon in args.horizons:
            base = np.mean([r["test_onset_f1"] for r in rows if r["horizon"] == horizon and r["features"] == "none"])
            for name in extras:
                f1 = {
                    split: np.array(
                        [r[f"{split}_onset_f1"] for r in rows if r["horizon"] == horizon and r["features"] == name]
                    )
                    for split in ("val", "test")
                }
                cells = [f"{v.mean():.3f} ({v.min():.3f}-{v.max():.3f})" for v in f1.values()]
                lines.append(f"| {horizon} | {name} | {cells[0]} | {cells[1]} | {f1['test'].mean() - base:+.3f} |")
        lines += ["", *band_table(args.collection, args.horizons, extras["truth"])]
        (out / "ceiling.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
