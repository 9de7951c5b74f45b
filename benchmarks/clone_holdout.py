"""How well a clone's fit carries to episodes it did not see, per input variant: the actor refit on a DAgger
run's demonstrations with one episode in five held out.

  python benchmarks/clone_holdout.py logs/belief/head-first-arm-seed0 "as is" offset "no z" "no z offset"

Reads the run's demonstrations.npz and clone.pt (a head observation with the command's lead), refits an
actor as ``rl.demonstrations.clone`` does (two tanh layers of 64, the inputs standardised, squared error on
the normalised action, Adam 1e-3, batches of 256, 100 epochs) on four episodes in five, and prints the
squared error on the held-out fifth beside the training one, and over the held-out searching steps (|f_z|
over 5 N, the command's target 1-9 mm from the believed hole) per band of that radius the median distance
between the refit's step and the teacher's label (mm). Variants of the input: ``as is`` (the observation),
``offset`` (with the target's offset from the believed hole, clipped to ±1 cm:
``representation_head_first_search``), ``no z`` (without z) and ``no z offset``.
"""

import argparse
from pathlib import Path

import numpy as np
import torch

from vt_drake.policies.observation import SEARCH_WINDOW, z_size
from vt_drake.policies.torch_policy import ACTION_MAPS, load_policy

VARIANTS = ("as is", "offset", "no z", "no z offset")
SEARCHING_FORCE = 5.0  # N, |f_z| of the newest F/T sample


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a DAgger run's folder (demonstrations.npz, clone.pt)")
    parser.add_argument("variants", nargs="+", choices=VARIANTS)
    parser.add_argument("--epochs", type=int, default=100)
    args = parser.parse_args()
    network, model, kind = load_policy(args.run / "clone.pt")
    with np.load(args.run / "demonstrations.npz", allow_pickle=False) as saved:
        observation, action, episode = saved["observation"], saved["action"], saved["episode"]
    z = z_size(kind, model)
    offset = observation[:, z : z + 2] + observation[:, z + 12 : z + 14]  # the target's from the believed hole
    r = np.linalg.norm(offset, axis=1)
    searching = (np.abs(observation[:, z + 8]) > SEARCHING_FORCE) & (r > 0.001) & (r < 0.009)
    label = network.max_action * ACTION_MAPS[network.action_map](np.clip(action, -1, 1))
    held_out = episode % 5 == 0
    clipped = np.clip(offset, -SEARCH_WINDOW, SEARCH_WINDOW)
    inputs = {
        "as is": observation,
        "offset": np.concatenate([observation, clipped], 1),
        "no z": observation[:, z:],
        "no z offset": np.concatenate([observation[:, z:], clipped], 1),
    }
    for name in args.variants:
        x = inputs[name]
        mean, std = x[~held_out].mean(0), x[~held_out].std(0) + 1e-8
        x = torch.as_tensor((x - mean) / std, dtype=torch.float32)
        y = torch.as_tensor(action, dtype=torch.float32)
        torch.manual_seed(0)
        actor = torch.nn.Sequential(
            torch.nn.Linear(x.shape[1], 64),
            torch.nn.Tanh(),
            torch.nn.Linear(64, 64),
            torch.nn.Tanh(),
            torch.nn.Linear(64, 3),
        )
        optimizer = torch.optim.Adam(actor.parameters(), lr=1e-3)
        train = torch.as_tensor(np.flatnonzero(~held_out))
        for _ in range(args.epochs):
            for index in train[torch.randperm(len(train))].split(256):
                loss = ((actor(x[index]) - y[index]) ** 2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        with torch.no_grad():
            fit = actor(x).numpy()
        step = network.max_action * ACTION_MAPS[network.action_map](np.clip(fit, -1, 1))
        error = [float(((fit[rows] - action[rows]) ** 2).mean()) for rows in (held_out, ~held_out)]
        bands = []
        for lo, hi in ((1, 2), (2, 3), (3, 5), (5, 9)):
            rows = held_out & searching & (r >= lo / 1e3) & (r < hi / 1e3)
            apart = 1e3 * np.linalg.norm(step[rows, :2] - label[rows, :2], axis=1)
            bands.append(f"{lo}-{hi} mm {np.median(apart):.3f}")
        print(f"{name}: squared error held out {error[0]:.4f}, trained on {error[1]:.4f}; step from label: {bands}")


if __name__ == "__main__":
    main()
