"""The Ray execution layer, in one run: start-up, overhead against a plain process pool, two-node scaling, a soak.

  python benchmarks/bench_cluster.py [--episodes 8] [--max-steps 100] [--soak 200]

1. Start-up: seconds to start the local Ray instance (``vt_drake.cluster.connect``).
2. Overhead: the same collection episodes (``recorded_episode``: simulate, record, return the bytes)
   on this machine's cores, through Ray and through ``concurrent.futures.ProcessPoolExecutor``,
   side by side: states/s and the ratio (target: Ray at most 5 % slower).
3. Scaling: a two-node cluster on this machine (``ray.cluster_utils.Cluster``), 1 and 2 CPUs per
   node: states/s (on a 2-core machine, 2 per node oversubscribes it: the row shows the cost).
4. Soak: ``--soak`` consecutive episodes in one worker process (a Ray actor, never replaced), its
   resident memory every 10 episodes (target: growth at most 5 % after the first 20). Task workers
   are replaced every ``cluster.MAX_CALLS`` tasks because this grows.
"""

import argparse
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import ray

from vt_drake.cluster import connect, run
from vt_drake.dataset.collect import episode_spec, recorded_episode


def specs(count: int, max_steps: int, offset: int = 0):
    return [episode_spec(offset + i, 0, ["square"], 0.5, 0.004, max_steps) for i in range(count)]


def states_per_s(results, began) -> float:
    return sum(row["steps"] for row, _ in results) / (time.perf_counter() - began)


def rss_mb() -> float:
    with open(f"/proc/{os.getpid()}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS")) / 1024


@ray.remote(num_cpus=1)
class Soak:
    def episodes(self, items) -> list[tuple[int, float]]:
        out = []
        for k, spec in enumerate(items, 1):
            recorded_episode(spec)
            if k % 10 == 0:
                out.append((k, rss_mb()))
        return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=8)
    parser.add_argument("--max-steps", type=int, default=100)
    parser.add_argument("--soak", type=int, default=200)
    args = parser.parse_args()
    cores = os.cpu_count()

    began = time.perf_counter()
    connect(None, cores)
    print(f"1. local Ray instance started in {time.perf_counter() - began:.1f} s ({cores} CPUs)")

    work = specs(args.episodes, args.max_steps)
    list(run(recorded_episode, specs(cores, 10, 10**6), cores))  # warm the workers: imports, VTK
    began = time.perf_counter()
    through_ray = states_per_s([result for _, result in run(recorded_episode, work, 2 * cores)], began)
    with ProcessPoolExecutor(cores, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(recorded_episode, specs(cores, 10, 10**6)))  # warm, as above
        began = time.perf_counter()
        through_pool = states_per_s(list(pool.map(recorded_episode, work)), began)
    print(
        f"2. {args.episodes} episodes of up to {args.max_steps} steps: Ray {through_ray:.1f} states/s, "
        f"process pool {through_pool:.1f} states/s: Ray at {through_ray / through_pool:.3f}x (target >= 0.95)"
    )
    ray.shutdown()

    from ray.cluster_utils import Cluster

    for per_node in (1, 2):
        cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": per_node})
        cluster.add_node(num_cpus=per_node)
        connect(cluster.address)
        list(run(recorded_episode, specs(2 * per_node, 10, 10**6), 2 * per_node))
        began = time.perf_counter()
        rate = states_per_s([r for _, r in run(recorded_episode, work, 4 * per_node)], began)
        print(f"3. two nodes x {per_node} CPU: {rate:.1f} states/s")
        ray.shutdown()
        cluster.shutdown()

    connect(None, cores)
    samples = ray.get(Soak.remote().episodes.remote(specs(args.soak, args.max_steps, 2 * 10**6)))
    print("4. soak: resident memory of one worker (MB) after k episodes")
    print("   " + "  ".join(f"{k}: {mb:.0f}" for k, mb in samples))
    base = next((mb for k, mb in samples if k >= 20), samples[0][1])
    print(f"   growth after episode 20: {100 * (samples[-1][1] / base - 1):+.1f} % (target <= 5 %)")


if __name__ == "__main__":
    main()
