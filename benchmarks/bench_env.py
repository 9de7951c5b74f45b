"""Environment speed, in one run: steps/s in one process and vectorised, and where a step's time goes.

  python benchmarks/bench_env.py [--steps 200] [--envs 2]

The observation is the representation's features (an untrained model of the
real architecture: the cost is the same), actions are random, the RGB camera
renders every step. Target: >= 40 policy steps/s per core.
"""

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from vt_drake.learning.model import MultimodalModel
from vt_drake.learning.train import save_checkpoint
from vt_drake.policies.torch_policy import PolicyNetwork
from vt_drake.rl.env import PegInsertionEnv, make_vector_env


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--envs", type=int, default=2)
    args = parser.parse_args()
    torch.manual_seed(0)
    checkpoint = Path(tempfile.mkdtemp()) / "representation.pt"
    save_checkpoint(
        checkpoint,
        MultimodalModel(),
        None,
        0,
    )

    cores = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cores)})  # the single-process row runs on one core...
    torch.set_num_threads(1)  # ...and so must torch's thread pool
    env = PegInsertionEnv("square", checkpoint=str(checkpoint), max_steps=100)
    policy = PolicyNetwork()
    observation, _ = env.reset(seed=0)
    policy_time, start = 0.0, time.perf_counter()
    for _ in range(args.steps):
        t = time.perf_counter()
        with torch.no_grad():
            mean, _ = policy(torch.from_numpy(observation)[None])
        policy_time += time.perf_counter() - t
        observation, _, terminated, truncated, _ = env.step(
            mean[0].numpy() + np.random.default_rng(0).normal(0, 0.003, 3)
        )
        if terminated or truncated:
            observation, _ = env.reset()
    wall = time.perf_counter() - start
    print(f"one process on one core: {args.steps / wall:.1f} steps/s (target >= 40)")
    shares = {**env.timings, "policy": policy_time}
    shares["other (python, numpy)"] = wall - sum(shares.values())
    for name, seconds in shares.items():
        print(f"  {name:24s} {100 * seconds / wall:5.1f} %")

    os.sched_setaffinity(0, cores)  # the workers may use every core
    vector = make_vector_env(args.envs, scenario="square", checkpoint=str(checkpoint), max_steps=100)
    vector.reset()
    start = time.perf_counter()
    for _ in range(args.steps // args.envs):
        vector.step(np.random.default_rng(0).uniform(-0.01, 0.01, (args.envs, 3)).astype(np.float32))
    wall = time.perf_counter() - start
    print(
        f"{args.envs} worker processes on {len(cores)} cores: "
        f"{args.steps // args.envs * args.envs / wall:.1f} steps/s in all"
    )
    vector.close()


if __name__ == "__main__":
    main()
