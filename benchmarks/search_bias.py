"""How a clone's search steps differ from its teacher's labels: the mean radial and tangential step about
the believed hole, on a DAgger run's own demonstrations.

  python benchmarks/search_bias.py logs/belief/head-first-offset-seed0

Reads the run's demonstrations.npz (every round's observations and the teacher's labels, as the clone was
fit to them) and its clone.pt, on a head observation with the command's lead
(``representation_head_lead`` or ``representation_head_first_lead``: the tip's offset from the head's hole,
then the lead, so the command's target's offset from the believed hole is their sum). Over the searching
steps (|f_z| above 5 N with that offset between 1 and 9 mm), per DAgger round and per band of radius, it
prints the teacher's mean radial step (outward positive) beside the clone's for the same observations, and
the tangential ones (mm a step). The offset spiral grows by b v / r a step (0.013 mm at 3 mm, b = pitch /
2π): a clone whose radial step is below its teacher's by more than that stops the spiral's growth
(results/belief/README.md).
"""

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from vt_drake.policies.observation import LEAD, z_size
from vt_drake.policies.torch_policy import ACTION_MAPS, load_policy

SEARCHING_FORCE = 5.0  # N, |f_z| of the newest F/T sample


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a DAgger run's folder (demonstrations.npz, clone.pt)")
    args = parser.parse_args()
    network, model, kind = load_policy(args.run / "clone.pt")
    if kind not in LEAD:
        raise SystemExit(f"{args.run}/clone.pt observes {kind!r}: expected one of {LEAD}")
    with np.load(args.run / "demonstrations.npz", allow_pickle=False) as saved:
        observation, action, episode = saved["observation"], saved["action"], saved["episode"]
    z = z_size(kind, model)
    label = network.max_action * ACTION_MAPS[network.action_map](np.clip(action, -1.0, 1.0))
    with torch.no_grad():
        clone = np.stack([network.act(o, None) for o in observation])
    offset = observation[:, z : z + 2] + observation[:, z + 12 : z + 14]  # the target's from the believed hole
    r = np.linalg.norm(offset, axis=1)
    searching = (np.abs(observation[:, z + 8]) > SEARCHING_FORCE) & (r > 0.001) & (r < 0.009)
    outward = offset / np.maximum(r, 1e-12)[:, None]
    along = np.stack([-outward[:, 1], outward[:, 0]], axis=1)
    # each episode's DAgger round (0: the teacher's own), from the rounds' episode counts
    counts = [row["episodes"] for row in json.loads((args.run / "demonstrations.json").read_text())["rounds"]]
    rounds = np.searchsorted(np.cumsum(counts), episode, side="right")
    rows = [("every round", searching)] + [(f"round {k}", searching & (rounds == k)) for k in np.unique(rounds)]
    rows += [
        (f"{lo}-{hi} mm", searching & (r >= lo / 1e3) & (r < hi / 1e3)) for lo, hi in ((1, 2), (2, 3), (3, 5), (5, 9))
    ]
    print("steps | radial: teacher, clone | tangential: teacher, clone (mm a step)")
    for name, rows_in in rows:
        mean = [
            1e3 * (steps[rows_in, :2] * unit[rows_in]).sum(1).mean()
            for unit in (outward, along)
            for steps in (label, clone)
        ]
        print(f"{name}: {rows_in.sum()} | {mean[0]:+.4f}, {mean[1]:+.4f} | {mean[2]:+.3f}, {mean[3]:+.3f}")


if __name__ == "__main__":
    main()
