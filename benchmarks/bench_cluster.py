"""The Ray execution layer, in one run: start-up, overhead against a plain process pool, two-node scaling, a soak.

  python benchmarks/bench_cluster.py [--episodes 32] [--max-steps 100] [--soak 200]

1. Start-up: seconds to start the local Ray instance (``vt_drake.cluster.connect``).
2. Overhead: the same collection episodes (``recorded_episode``: simulate, record, return the bytes)
   and heuristic-table episodes (500 steps at most, 4 mm belief error: it searches) on this
   machine's cores, through Ray and through ``concurrent.futures.ProcessPoolExecutor``,
   side by side, twice, alternated, after warming every worker: states/s and the ratio (target:
   Ray at most 5 % slower).
3. Scaling: a two-node cluster on this machine (``ray.cluster_utils.Cluster``), 1 and 2 CPUs per
   node: states/s (on a 2-core machine, 2 per node oversubscribes it: the row shows the cost).
4. Soak: ``--soak`` consecutive episodes in one worker process (a Ray actor), each a recorded
   collection episode (``run_episode`` with recording) and an env episode (``reset`` and
   ``--max-steps`` random ``step``s, privileged-state observation), its resident memory every 10
   (target: growth at most 5 % after the first 20).
"""

import argparse
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import ray

from vt_drake.cluster import connect, run
from vt_drake.dataset.collect import episode_spec, recorded_episode
from vt_drake.heuristic_table import episode as heuristic_episode


def specs(count: int, max_steps: int, offset: int = 0):
    return [episode_spec(offset + i, 0, ["square"], 0.5, 0.004, max_steps) for i in range(count)]


def rss_mb() -> float:
    with open(f"/proc/{os.getpid()}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


@ray.remote(num_cpus=1)
class Soak:
    def episodes(self, items) -> list[tuple[int, float]]:
        from vt_drake.rl.env import PegInsertionEnv

        env = PegInsertionEnv("square", max_steps=items[0].max_steps, observation="state")
        out = []
        for k, spec in enumerate(items, 1):
            recorded_episode(spec)
            env.reset(seed=spec.seed)
            env.action_space.seed(spec.seed)
            done = False
            while not done:
                _, _, terminated, truncated, _ = env.step(env.action_space.sample())
                done = terminated or truncated
            if k % 10 == 0:
                out.append((k, rss_mb()))
        return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=32)
    parser.add_argument("--max-steps", type=int, default=100)
    parser.add_argument("--soak", type=int, default=200)
    args = parser.parse_args()
    cores = os.cpu_count()

    began = time.perf_counter()
    connect(None, cores)
    print(f"1. local Ray instance started in {time.perf_counter() - began:.1f} s ({cores} CPUs)")

    work = specs(args.episodes, args.max_steps)
    table = [("square", seed, 0.002, "heuristic", 0.004, 1.0) for seed in range(args.episodes // 2)]
    workloads = {  # name: (task, items, states of a result)
        "collection": (recorded_episode, work, lambda result: result[0]["steps"]),
        "heuristic table": (heuristic_episode, table, lambda result: result["steps"]),
    }
    warm = specs(4 * cores, 10, 10**6)  # each worker builds its loops (random and heuristic): imports, VTK
    list(run(recorded_episode, warm, cores))
    with ProcessPoolExecutor(cores, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(recorded_episode, warm))
        for name, (task, items, steps) in workloads.items():
            ratios = []
            for repeat in (1, 2):  # alternated, so that a drift of the machine's speed falls on both
                began = time.perf_counter()
                through_ray = sum(steps(r) for _, r in run(task, items, 2 * cores)) / (time.perf_counter() - began)
                began = time.perf_counter()
                through_pool = sum(steps(r) for r in pool.map(task, items)) / (time.perf_counter() - began)
                ratios.append(through_ray / through_pool)
                print(
                    f"2. {name}, {len(items)} episodes, repeat {repeat}: Ray {through_ray:.1f} states/s, "
                    f"process pool {through_pool:.1f} states/s: Ray at {ratios[-1]:.3f}x"
                )
            print(f"   {name}: Ray at {sum(ratios) / len(ratios):.3f}x a process pool (target >= 0.95)")
    ray.shutdown()

    from ray.cluster_utils import Cluster

    for per_node in (1, 2):
        cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": per_node})
        cluster.add_node(num_cpus=per_node)
        connect(cluster.address)
        list(run(recorded_episode, specs(2 * per_node, 10, 10**6), 2 * per_node))
        began = time.perf_counter()
        rate = sum(r[0]["steps"] for _, r in run(recorded_episode, work, 4 * per_node)) / (time.perf_counter() - began)
        print(f"3. two nodes x {per_node} CPU: {rate:.1f} states/s")
        ray.shutdown()
        cluster.shutdown()

    if args.soak:  # --soak 0 skips it
        connect(None, cores)
        samples = ray.get(Soak.remote().episodes.remote(specs(args.soak, args.max_steps, 2 * 10**6)))
        print("4. soak: resident memory of one worker (MB) after k episodes")
        print("   " + "  ".join(f"{k}: {mb:.0f}" for k, mb in samples))
        base = next((mb for k, mb in samples if k >= 20), samples[0][1])
        print(f"   growth after episode 20: {100 * (samples[-1][1] / base - 1):+.1f} % (target <= 5 %)")


if __name__ == "__main__":
    main()
