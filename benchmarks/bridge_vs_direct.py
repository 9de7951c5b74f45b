"""The same episodes in the direct loop and through the LCM bridge (vt_drake/hardware.py), seed by seed.

  python benchmarks/bridge_vs_direct.py --policies heuristic learned --episodes 10 --out results/hardware/bridge.json

Seeds: the validation set's first (rl.evaluation.PROTOCOLS["validation"]), 25 s to complete and the 2 s hold
(the evaluation protocol). The heuristic is told the hole through the arm side's calibration (the sampled
box's hole, as a cell calibrates it); the learned policy reads only the camera, F/T and proprioception. Per
episode: each loop's outcome, completion time, peak contact force (the plant's truth, every plant step), the
bridge's held steps and wall time.
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.hardware import Bridge
from vt_drake.rl.evaluation import HOLD, PROTOCOLS
from vt_drake.scenario import load_scenario


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policies", nargs="+", default=["heuristic", "learned"])
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    scenario = load_scenario("square")
    scenario = dataclasses.replace(
        scenario, hardware=dataclasses.replace(scenario.hardware, hole_position=[0.6, 0, 0.04])
    )
    first = PROTOCOLS["validation"].seeds[0]
    rows = {}
    for policy in args.policies:
        loop, bridge = build_closed_loop(scenario, policy), Bridge(scenario, policy)
        rows[policy] = []
        for seed in range(first, first + args.episodes):
            start = time.perf_counter()
            direct = run_episode(loop, seed, scenario.duration, settle=HOLD)
            direct_wall = time.perf_counter() - start
            start = time.perf_counter()
            bridged = bridge.run_episode(seed, scenario.duration, settle=HOLD, calibrate=policy == "heuristic")
            row = {
                "seed": seed,
                "direct": {
                    "outcome": direct.outcome,
                    "completion_time": direct.completion_time,
                    "peak_contact_force": round(direct.peak_contact_force, 2),
                    "wall_s": round(direct_wall, 1),
                },
                "bridge": {
                    "outcome": bridged.outcome,
                    "completion_time": bridged.completion_time,
                    "peak_contact_force": round(bridged.peak_contact_force, 2),
                    "stale_steps": bridged.stale_steps,
                    "arm_stop": bridged.arm_stop,
                    "driver_stop": bridged.driver_stop,
                    "wall_s": round(time.perf_counter() - start, 1),
                },
            }
            rows[policy].append(row)
            print(policy, json.dumps(row), flush=True)
    summary = {}
    for policy, episodes in rows.items():
        same = [r for r in episodes if r["direct"]["outcome"] == r["bridge"]["outcome"]]
        both = [r for r in same if r["direct"]["outcome"] == "completed"]
        force = [abs(r["bridge"]["peak_contact_force"] - r["direct"]["peak_contact_force"]) for r in both]
        timing = [abs(r["bridge"]["completion_time"] - r["direct"]["completion_time"]) for r in both]
        summary[policy] = {
            "episodes": len(episodes),
            "same_outcome": len(same),
            "completed_by_both": len(both),
            "peak_force_difference_N": {"median": float(np.median(force)), "max": float(max(force))} if force else None,
            "completion_time_difference_s": {"median": float(np.median(timing)), "max": float(max(timing))}
            if timing
            else None,
            "wall_s_per_episode": {
                "direct": float(np.mean([r["direct"]["wall_s"] for r in episodes])),
                "bridge": float(np.mean([r["bridge"]["wall_s"] for r in episodes])),
            },
        }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(
        json.dumps(
            {
                "command": "python benchmarks/bridge_vs_direct.py " + " ".join(argv or []),
                "summary": summary,
                "episodes": rows,
            },
            indent=1,
        )
        + "\n"
    )
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
