"""Where the hole labels' two completions differ: the plant's stage and the arm's kinematics.

  python benchmarks/kinematic_completion.py --collection logs/square-400 --out results/hole/kinematic-completion.json

The representation's hole head and the experience locator are labelled with the tip where an episode
completed (``dataset.training.completion_labels``). Completion used to be the plant's stage (the manifest's
outcome); it is now the robot's own kinematics (``dataset.training.kinematic_completed``: the tip's height
from the joint positions within eps_bottom of the hole's bottom, against the calibrated box top). For every
episode of a collection this writes both, counts the four cases, and for the episodes both call completed
the largest difference between the label of today (``completion_label``) and the one before (p_WE of the
episode's last complete logged step).
"""

import argparse
import json
from pathlib import Path

import numpy as np

from vt_drake.dataset.manifest import read_manifest
from vt_drake.dataset.training import completion_label
from vt_drake.recording.reader import open_log


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--collection", required=True)
    parser.add_argument("--out", required=True, help="JSON: the counts and every episode's row")
    args = parser.parse_args(argv)
    folder = Path(args.collection)
    rows, differences = [], []
    for row in read_manifest(folder):
        log = open_log(folder / row["file"])
        plant, tip = row["outcome"] == "completed", completion_label(log)
        rows.append({"episode": row["episode"], "policy": row["policy"], "plant": plant, "kinematics": tip is not None})
        if plant and tip is not None:
            before = log.load_episode(0)["proprio"][-1, :3]  # the label when the plant's stage said completed
            differences.append(float(np.abs(tip - before).max()))
    counts = {
        f"plant {'completed' if p else 'not'}, kinematics {'completed' if k else 'not'}": sum(
            r["plant"] == p and r["kinematics"] == k for r in rows
        )
        for p in (True, False)
        for k in (True, False)
    }
    result = {
        "collection": str(folder),
        "episodes": len(rows),
        "counts": counts,
        "largest_label_difference_m": max(differences, default=None),
        "per_episode": rows,
    }
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(json.dumps({k: result[k] for k in ("episodes", "counts", "largest_label_difference_m")}, indent=1))


if __name__ == "__main__":
    main()
