"""The contact label's threshold against the plant's ground truth, on a recorded collection.

  python benchmarks/contact_threshold.py --collection logs/square --episodes 30 --thresholds 2 3

For the first ``--episodes`` logs of the manifest: the free-space peak |f| of a
step (median and 90th percentile, steps with no plant contact), and for each
threshold the label's accuracy, precision and recall against ``/task/contact``
(the README's figures behind ``CONTACT_FORCE``).
"""

import argparse
from pathlib import Path

import numpy as np

from vt_drake.dataset.labels import contact_accuracy, contact_label
from vt_drake.dataset.manifest import read_manifest
from vt_drake.recording.reader import open_log


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--collection", default="logs/dataset")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--thresholds", type=float, nargs="+", default=[2.0, 3.0])
    args = parser.parse_args()
    folder = Path(args.collection)
    ft_next, truth = [], []
    for row in read_manifest(folder)[: args.episodes]:
        episode = open_log(folder / row["file"]).load_episode(0)
        ft_next.append(episode["ft_next"])
        truth.append(episode["contact_next"])
    ft_next, truth = np.concatenate(ft_next), np.concatenate(truth).astype(bool)
    peak = np.linalg.norm(ft_next[..., :3], axis=-1).max(axis=-1)
    median, p90 = np.quantile(peak[~truth], [0.5, 0.9])
    print(f"{len(truth)} steps, {truth.sum()} in contact; free-space peak |f|: median {median:.2f} N, 90 % {p90:.2f} N")
    for threshold in args.thresholds:
        stats = contact_accuracy(contact_label(ft_next, threshold), truth)
        print(
            f"threshold {threshold:g} N: accuracy {stats['accuracy']:.3f}, precision {stats['precision']:.3f}, "
            f"recall {stats['recall']:.3f}"
        )


if __name__ == "__main__":
    main()
