"""Cost of MCAP recording, file size, and episode loading, measured in one run.

  python benchmarks/bench_recording.py [--scenario square] [--seconds 5] [--repeats 3] [--breakdown]

1. ``vt-sim --record`` against ``vt-sim`` (the user's commands: the same build and ``run_episode`` as
   sims/simulate.py times; the heuristic renders nothing unless recording): the ratio of wall times is
   the recording's cost (target <= 1.15). Beside it, against the loop with the RGB camera held at 20 Hz
   (as a learned policy reads it): what recording adds where the image is rendered anyway;
2. MB written per simulated second with zstd chunks (target <= 1.5);
3. loading one 500-step episode (25 s, random policy) into arrays (target <= 2 s);
4. with ``--breakdown``: for each group of topics, the default topics but that group recorded; the
   group's cost is the wall time it adds per simulated second; and the live depth and label renders
   (off by default: the dataset renders them offline) added to the default topics.
The default topics are recorded (what a robot senses and the plant's truth; no depth or label images).
One pinned core; rounds interleave the variants so the machine's drift hits all of them alike.
"""

import argparse
import contextlib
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

LIVE_RENDERS = ("/camera/depth", "/camera/label")
GROUPS = {
    "/camera/rgb (20 Hz)": ["/camera/rgb"],
    "200 Hz JSON topics": [t.name for t in TOPICS if t.rate == 200.0 and t.json_schema is not None],
    "/ft/wrench (1 kHz)": ["/ft/wrench"],
    "/tf (20 Hz)": ["/tf"],
}


def recording(scenario, off=(), on=()):
    """``scenario`` recording its default topics but ``off``, and ``on`` too."""
    topics = {name: TopicConfig(enabled=False) for name in off} | {name: TopicConfig() for name in on}
    return dataclasses.replace(scenario, recording=RecordingConfig(topics=topics))


def time_loop(scenario, seconds, seed, path=None, camera=False):
    """Wall seconds for ``seconds`` of the closed loop; records to ``path`` when given, and holds the RGB
    image at the policy rate when ``camera``."""
    loop = build_closed_loop(scenario, "heuristic", record=path is not None)
    if camera:
        builder = DiagramBuilder()
        builder.AddNamedSystem("closed_loop", loop.diagram)
        hold(builder, loop.diagram.GetOutputPort("camera.rgb"), scenario.control.policy_period)
        simulator = Simulator(builder.Build())
        loop.reset(simulator.get_mutable_context(), seed)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(seconds)
        return time.perf_counter() - start
    start = time.perf_counter()  # as sims/simulate.py times it: the sink's opening and closing included
    with McapSink(path, scenario, overwrite=True) if path else contextlib.nullcontext() as sink:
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
    variants = {  # name: (scenario, records, camera held)
        "vt-sim": (scenario, False, False),
        "vt-sim --record": (scenario, True, False),
        "camera held, not recording": (scenario, False, True),
    }
    if args.breakdown:
        variants |= {f"recording, {name} off": (recording(scenario, off=t), True, False) for name, t in GROUPS.items()}
        variants["recording, live depth + label on"] = (recording(scenario, on=LIVE_RENDERS), True, False)
    times = {name: [] for name in variants}
    for _ in range(args.repeats):
        for name, (config, records, camera) in variants.items():
            path = folder / f"{len(times[name]) % 2}.mcap" if records else None
            times[name].append(time_loop(config, args.seconds, args.seed, path, camera))
    size_mb = (folder / "0.mcap").stat().st_size / 1e6
    median = {name: statistics.median(t) for name, t in times.items()}
    print(f"scenario {args.scenario}, {args.seconds:g} s simulated, {args.repeats} rounds, one core (wall s)")
    for name, t in times.items():
        print(f"  {name:36s} " + " ".join(f"{x:.2f}" for x in t))
    ratio = median["vt-sim --record"] / median["vt-sim"]
    print(f"recording cost: x{ratio:.2f} vt-sim's time (medians; target <= 1.15)")
    held = median["vt-sim --record"] / median["camera held, not recording"]
    print(f"  x{held:.2f} the loop that renders its RGB image anyway (a learned policy's)")
    print(f"file: {size_mb / args.seconds:.2f} MB per simulated second (target <= 1.5)")
    added = (median["vt-sim --record"] - median["vt-sim"]) / args.seconds
    print(f"recording adds {added:.3f} wall s per simulated s; of that (medians):")
    for name in GROUPS if args.breakdown else ():
        cost = (median["vt-sim --record"] - median[f"recording, {name} off"]) / args.seconds
        print(f"  {name:24s} {cost:.3f} s")
    if args.breakdown:
        live = (median["recording, live depth + label on"] - median["vt-sim --record"]) / args.seconds
        print(f"  live depth + label renders, were they recorded: +{live:.3f} s")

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
