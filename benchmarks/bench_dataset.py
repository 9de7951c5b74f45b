"""Dataset throughput, measured in one run: collection states/s, cache build, loader samples/s.

  python benchmarks/bench_dataset.py [--episodes 8] [--max-steps 100] [--workers 2]

Collects a small collection with the default mix on all cores, projects the
time for the paper's 100k states, builds the training cache, measures the
DataLoader's samples/s (0 and 2 worker processes), and reports the F/T contact
heuristic's accuracy against the plant's ground truth on that collection.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from vt_drake.dataset.collect import collect
from vt_drake.dataset.labels import CONTACT_FORCE, contact_accuracy
from vt_drake.dataset.training import build_cache, make_loader


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--max-steps", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", help="collection folder (default: a temporary one)")
    args = parser.parse_args()
    folder = Path(args.out or tempfile.mkdtemp(prefix="vt_dataset_"))

    start = time.perf_counter()
    rows = collect(folder, episodes=args.episodes, workers=args.workers, max_steps=args.max_steps, progress=False)
    wall = time.perf_counter() - start
    states = sum(r["steps"] for r in rows)
    rate = states / wall
    policies = {p: sum(r["policy"] == p for r in rows) for p in ("random", "heuristic")}
    print(f"collection: {len(rows)} episodes {policies}, {states} states in {wall:.0f} s on {args.workers} workers")
    print(f"  {rate:.1f} states/s -> 100k states in {100_000 / rate / 3600:.1f} h")

    start = time.perf_counter()
    cache = build_cache(folder, force=True)
    print(f"cache build: {time.perf_counter() - start:.1f} s for {states} states")

    for workers in (0, 2):
        loader = make_loader(folder, "train", batch_size=32, workers=workers)
        start, n = time.perf_counter(), 0
        for _ in range(2):
            for batch in loader:
                n += len(batch["image"])
        print(f"loader, {workers} workers: {n / (time.perf_counter() - start):.0f} samples/s")

    contact = np.load(cache / "contact.npy")
    truth = np.load(cache / "contact_truth.npy")
    stats = contact_accuracy(contact, truth)
    print(
        f"contact heuristic (|f| > {CONTACT_FORCE} N in the next step) vs plant contact: accuracy "
        f"{stats['accuracy']:.3f}, precision {stats['precision']:.3f}, recall {stats['recall']:.3f} "
        f"({stats['positives']} contact steps of {stats['samples']})"
    )


if __name__ == "__main__":
    main()
