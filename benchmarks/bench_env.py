"""Environment speed, in one run: steps/s per observation kind, in one process and vectorised.

  python benchmarks/bench_env.py [--steps 200] [--envs 2]
  python benchmarks/bench_env.py --against REV [--kinds full] [--rounds 3]

Observations: ``state`` (the privileged oracle: no render, no encoder), ``full``
(the Full representation's z: render + encoder), ``full_located`` (the shipped
policy's: z beside the hole locator's estimate, one more small CNN per step) and
``no_vision`` (a No vision representation: the env renders nothing, the encoder
gets a black image).
Untrained models of the real architecture (the cost is the same), random
actions around a small policy's mean. For each kind: steps/s in one process on
one core (where a step's time goes: physics and control, render, encoder,
policy), and ``--envs`` worker processes on every core. Target for ``full``:
>= 55 policy steps/s per core.

``--against REV`` measures the one-core rows of ``--kinds`` with this tree's code
and with the code of git revision REV (exported to a temporary folder), in
alternating processes, ``--rounds`` times each, and prints both medians and
their ratio: a speed-up measured in one run, whatever the machine's speed that
hour.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from vt_drake.learning.checkpoint import save_checkpoint
from vt_drake.learning.locator import HoleLocator
from vt_drake.learning.model import ModelConfig, MultimodalModel
from vt_drake.policies.torch_policy import PolicyNetwork
from vt_drake.rl.env import PegInsertionEnv, make_vector_env

KINDS = {  # name: (modalities of the representation, observation)
    "state": (None, "state"),
    "full": ("full", "representation"),
    "full_located": ("full", "representation_located"),
    "no_vision": ("no_vision", "representation"),
}


def one_process(steps: int, **env_args) -> tuple[float, dict]:
    env = PegInsertionEnv("square", max_steps=100, **env_args)
    observation, _ = env.reset(seed=0)
    env.timings.clear()  # the first render starts VTK: not a step's cost
    policy = PolicyNetwork(env.observation_space.shape[0])
    rng = np.random.default_rng(0)
    policy_time, start = 0.0, time.perf_counter()
    for _ in range(steps):
        t = time.perf_counter()
        with torch.no_grad():
            mean, _ = policy(torch.from_numpy(observation)[None])
        policy_time += time.perf_counter() - t
        observation, _, terminated, truncated, _ = env.step(mean[0].numpy() + rng.normal(0, 0.003, 3))
        if terminated or truncated:
            observation, _ = env.reset()
    wall = time.perf_counter() - start
    shares = {**env.timings, "policy": policy_time}
    shares["other (python, numpy)"] = wall - sum(shares.values())
    return steps / wall, {name: seconds / wall for name, seconds in shares.items()}


def checkpoint_args(name: str, folder: Path) -> dict:
    """The env's arguments for an observation kind, an untrained checkpoint written into ``folder``."""
    modalities, observation = KINDS[name]
    env_args = {"observation": observation}
    if modalities is not None:
        torch.manual_seed(0)
        checkpoint = folder / f"{name}.pt"
        model = MultimodalModel(ModelConfig(modalities=modalities))
        model.locator = HoleLocator()  # read only by the located observation
        save_checkpoint(checkpoint, model, None, 0)
        env_args["checkpoint"] = str(checkpoint)
    return env_args


def pinned_one_process(steps: int, env_args: dict) -> tuple[float, dict]:
    cores = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(cores)})  # the single-process row runs on one core...
    torch.set_num_threads(1)  # ...and so must torch's thread pool
    try:
        return one_process(steps, **env_args)
    finally:
        os.sched_setaffinity(0, cores)


def against(revision: str, kinds: list[str], steps: int, rounds: int) -> None:
    """This tree's one-core rate of each kind beside that of ``revision``'s code, in alternating processes."""
    root = Path(__file__).resolve().parents[1]
    with tempfile.TemporaryDirectory() as old:
        archive = subprocess.run(["git", "-C", str(root), "archive", revision], check=True, capture_output=True)
        subprocess.run(["tar", "-x", "-C", old], input=archive.stdout, check=True)
        rates = {(tree, kind): [] for tree in ("this", revision) for kind in kinds}
        for _ in range(rounds):
            for kind in kinds:
                for tree, path in (("this", root), (revision, Path(old))):
                    command = [sys.executable, __file__, "--one", kind, "--steps", str(steps)]
                    environment = {**os.environ, "PYTHONPATH": str(path)}
                    out = subprocess.run(command, env=environment, check=True, capture_output=True, text=True).stdout
                    rates[tree, kind].append(json.loads(out.splitlines()[-1])["rate"])
    print(f"{'observation':<14}{'this tree':>11}{revision:>14}{'ratio':>8}   one core, medians of {rounds} rounds")
    for kind in kinds:
        now, before = statistics.median(rates["this", kind]), statistics.median(rates[revision, kind])
        runs = " ".join(f"{a:.1f}/{b:.1f}" for a, b in zip(rates["this", kind], rates[revision, kind], strict=True))
        print(f"{kind:<14}{now:>11.1f}{before:>14.1f}{now / before:>8.2f}   rounds (this/{revision}): {runs}")


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--envs", type=int, default=2)
    parser.add_argument("--against", metavar="REV", help="a git revision to compare this tree's code with")
    parser.add_argument("--kinds", nargs="+", choices=list(KINDS), default=["full"], help="with --against")
    parser.add_argument("--rounds", type=int, default=3, help="with --against")
    parser.add_argument("--one", choices=list(KINDS), help=argparse.SUPPRESS)  # one row, as JSON (--against's)
    args = parser.parse_args()
    if args.one:
        rate, shares = pinned_one_process(args.steps, checkpoint_args(args.one, Path(tempfile.mkdtemp())))
        print(json.dumps({"rate": rate, "shares": shares}))
        return
    if args.against:
        against(args.against, args.kinds, args.steps, args.rounds)
        return
    folder = Path(tempfile.mkdtemp())
    cores = os.sched_getaffinity(0)
    rows = []
    for name in KINDS:
        env_args = checkpoint_args(name, folder)
        rate, shares = pinned_one_process(args.steps, env_args)
        vector = make_vector_env(args.envs, scenario="square", max_steps=100, **env_args)
        vector.reset()
        rng = np.random.default_rng(0)
        start = time.perf_counter()
        for _ in range(args.steps // args.envs):
            vector.step(rng.uniform(-0.01, 0.01, (args.envs, 3)).astype(np.float32))
        vector_rate = args.steps // args.envs * args.envs / (time.perf_counter() - start)
        vector.close()
        rows.append((name, rate, vector_rate, shares))
    print(f"{'observation':<12}{'1 core':>10}{f'{args.envs} workers':>12}   where one core's step time goes")
    for name, rate, vector_rate, shares in rows:
        where = ", ".join(f"{k} {100 * v:.0f} %" for k, v in shares.items() if v >= 0.005)
        print(f"{name:<12}{rate:>10.1f}{vector_rate:>12.1f}   {where}")
    print(f"steps/s; {len(cores)} cores; target for full: >= 55 per core")


if __name__ == "__main__":
    main()
