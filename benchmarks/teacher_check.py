"""The heuristic as a teacher on z's hole head: its outcomes driving the env, per search mode.

  python benchmarks/teacher_check.py --search clock offset --scenario square_1mm --episodes 12

The heuristic believes the hole where the representation's hole head places it from the episode's first
observation (``PegInsertionEnv(expert="drives", expert_belief="head")``), with the hole policy's teacher
settings (``label_aligned`` 2 mm, ``slow_zone`` 8 mm: results/hole/policy-zhole-head-lead-slow8/) and each
``heuristic.search`` mode; episodes from env seeds 1000, 1001, ... of ``--max-steps`` steps, ending at the
completion. Prints the outcomes and the median steps per mode (results/belief/README.md).
"""

import argparse
import collections
import dataclasses

import numpy as np

from vt_drake.rl.env import PegInsertionEnv
from vt_drake.scenario import SEARCHES, load_scenario


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--search", nargs="+", choices=SEARCHES, default=list(SEARCHES))
    parser.add_argument("--scenario", default="square_1mm")
    parser.add_argument("--representation", default="results/hole/representation-hole.pt")
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--max-steps", type=int, default=200)
    args = parser.parse_args()
    base = load_scenario(args.scenario)
    for search in args.search:
        heuristic = dataclasses.replace(base.heuristic, search=search, label_aligned=0.002, slow_zone=0.008)
        env = PegInsertionEnv(
            dataclasses.replace(base, heuristic=heuristic),
            args.representation,
            max_steps=args.max_steps,
            observation="representation_head_lead",
            end_at_completion=True,
            expert="drives",
            expert_belief="head",
        )
        outcomes, steps = collections.Counter(), []
        for episode in range(args.episodes):
            env.reset(seed=1000 + episode)
            while True:
                _, _, terminated, truncated, info = env.step(np.zeros(3))  # the heuristic drives
                if terminated or truncated:
                    break
            outcomes[info["outcome"]] += 1
            steps.append(info["steps"])
        print(f"{search}: {dict(outcomes)}, median steps {int(np.median(steps))}", flush=True)


if __name__ == "__main__":
    main()
