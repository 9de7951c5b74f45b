"""The heuristic as a teacher on z's hole head: its outcomes driving the env, per search mode.

  python benchmarks/teacher_check.py --search clock offset --scenario square_1mm --episodes 12

The heuristic believes the hole where the representation's hole head places it from the episode's first
observation (``PegInsertionEnv(expert="drives", expert_belief="head")``), with the hole policy's teacher
settings (``label_aligned`` 2 mm, ``slow_zone`` 8 mm: results/hole/policy-zhole-head-lead-slow8/) and each
``heuristic.search`` mode; episodes from env seeds 1000, 1001, ... of ``--max-steps`` steps, ending at the
completion. Prints the outcomes and the median steps per mode, and how far the head's per-step estimate of
the hole (what ``representation_head_lead`` shows a student) is from the teacher's belief (the first
observation's estimate, what ``representation_head_first_lead`` holds), per stage: median and 90th
percentile over the steps, in mm (results/belief/README.md).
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
        outcomes, steps, drift = collections.Counter(), [], collections.defaultdict(list)
        for episode in range(args.episodes):
            observation, _ = env.reset(seed=1000 + episode)
            first = hole(env, observation)
            while True:
                observation, _, terminated, truncated, info = env.step(np.zeros(3))  # the heuristic drives
                drift[info["stage"]].append(1000 * np.linalg.norm(hole(env, observation) - first))
                if terminated or truncated:
                    break
            outcomes[info["outcome"]] += 1
            steps.append(info["steps"])
        print(f"{search}: {dict(outcomes)}, median steps {int(np.median(steps))}", flush=True)
        apart = {stage: f"{np.median(mm):.1f}/{np.percentile(mm, 90):.1f}" for stage, mm in drift.items()}
        print(f"  the per-step head from the teacher's belief (mm, median/90 %, by stage): {apart}", flush=True)


def hole(env, observation) -> np.ndarray:
    """The hole's xy (m, W) that the observation shows: the tip less its offset from the head's hole."""
    offset = observation[env.encoder.config.z_dim : env.encoder.config.z_dim + 2]
    return np.asarray(env.station_output("robot.ee_pose"))[:2] - offset


if __name__ == "__main__":
    main()
