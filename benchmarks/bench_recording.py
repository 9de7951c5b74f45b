"""Cost of MCAP recording, file size, and episode loading, measured in one run.

  python benchmarks/bench_recording.py [--scenario square] [--seconds 5] [--repeats 3] [--breakdown]

1. the closed loop (heuristic, RGB camera held at 20 Hz as a learned policy
   would read it) with recording off, and with every topic recorded: the ratio
   of wall times is the recording's cost (target <= 1.15);
2. MB written per simulated second with zstd chunks (target <= 1.5);
3. loading one 500-step episode (25 s, random policy) into arrays (target <= 2 s);
4. with ``--breakdown``: for each group of topics, every topic but that group
   recorded; the group's cost is the wall time it adds per simulated second.
One pinned core; rounds interleave the variants so the machine's drift hits both.
"""

import argparse
import dataclasses
import os
import statistics
import tempfile
import time
from pathlib import Path

from bench_station import hold
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.recording.reader import open_log
from vt_drake.recording.recorder import McapSink
from vt_drake.recording.topics import TOPICS
from vt_drake.scenario import RecordingConfig, TopicConfig, load_scenario

GROUPS = {
    "depth + label (20 Hz)": [t.name for t in TOPICS if t.name in ("/camera/depth", "/camera/label")],
    "200 Hz JSON topics": [t.name for t in TOPICS if t.rate == 200.0 and t.json_schema is not None],
    "/ft/wrench (1 kHz)": ["/ft/wrench"],
    "/tf (20 Hz)": ["/tf"],
}


def without(scenario, topics):
    """``scenario`` recording every topic but ``topics``."""
    off = {name: TopicConfig(enabled=False) for name in topics}
    return dataclasses.replace(scenario, recording=RecordingConfig(topics=off))


def time_loop(scenario, seconds, seed, path=None):
    """Wall seconds for ``seconds`` of the closed loop; records to ``path`` when given."""
    loop = build_closed_loop(scenario, "heuristic", record=path is not None)
    if path is None:
        builder = DiagramBuilder()
        builder.AddNamedSystem("closed_loop", loop.diagram)
        hold(builder, loop.diagram.GetOutputPort("camera.rgb"), scenario.control.policy_period)
        simulator = Simulator(builder.Build())
        loop.reset(simulator.get_mutable_context(), seed)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(seconds)
        return time.perf_counter() - start
    with McapSink(path, scenario, overwrite=True) as sink:
        start = time.perf_counter()
        run_episode(loop, seed, seconds, stop_on_completion=False, sink=sink)
        return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--breakdown", action="store_true", help="also time recording with each topic group off")
    args = parser.parse_args()
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    scenario = load_scenario(args.scenario)
    folder = Path(tempfile.mkdtemp(prefix="vt_bench_"))
    off, on = [], []
    groups = {name: [] for name in GROUPS} if args.breakdown else {}
    for _ in range(args.repeats):
        off.append(time_loop(scenario, args.seconds, args.seed))
        on.append(time_loop(scenario, args.seconds, args.seed, folder / "on.mcap"))
        for name, times in groups.items():
            times.append(time_loop(without(scenario, GROUPS[name]), args.seconds, args.seed, folder / "group.mcap"))
    size_mb = (folder / "on.mcap").stat().st_size / 1e6
    print(f"scenario {args.scenario}, {args.seconds:g} s simulated, {args.repeats} rounds, one core")
    print("recording off (wall s): " + " ".join(f"{x:.2f}" for x in off))
    print("recording on  (wall s): " + " ".join(f"{x:.2f}" for x in on))
    ratio = statistics.median(on) / statistics.median(off)
    print(f"recording cost: x{ratio:.2f} the closed loop's time (medians; target <= 1.15)")
    print(f"file: {size_mb / args.seconds:.2f} MB per simulated second (target <= 1.5)")
    added = (statistics.median(on) - statistics.median(off)) / args.seconds
    print(f"recording adds {added:.3f} wall s per simulated s; of that (medians, all topics minus the group):")
    for name, times in groups.items():
        print(f"  {name:24s} {(statistics.median(on) - statistics.median(times)) / args.seconds:.3f} s")

    long_log = folder / "episode500.mcap"
    loop = build_closed_loop(scenario, "random", record=True)
    with McapSink(long_log, scenario) as sink:
        result = run_episode(loop, args.seed, 25.0, sink=sink)
    loads = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        episode = open_log(long_log).load_episode(0)
        loads.append(time.perf_counter() - start)
    print(
        f"load {len(episode['action'])}-step episode ({result.steps} steps simulated, "
        f"{long_log.stat().st_size / 1e6:.1f} MB): {statistics.median(loads):.2f} s median (target <= 2)"
    )


if __name__ == "__main__":
    main()
