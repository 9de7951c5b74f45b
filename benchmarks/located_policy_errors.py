"""What a located policy's hole estimate gets wrong along its own episodes, and what a searching teacher needs.

  python benchmarks/located_policy_errors.py locator --policy logs/hole/policy-shippedz-explocated/clone.pt
  python benchmarks/located_policy_errors.py teacher --scenario square_1mm --error 0.003 --max-steps 400
  python benchmarks/located_policy_errors.py trace --policy logs/hole/policy-zhole-proprio/clone.pt --episodes 12

``locator``: the policy (a ``representation_located`` checkpoint) drives ``PegInsertionEnv`` on held-out
seeds (2 000 000 on, mean action); at every step the observation's tip-from-the-located-hole p_WE − p̂_WH
is compared with the plant's p_HE (H ∥ W in the shipped scenarios): the xy error (mm) at the first step,
its median and 90th percentile over the episode, and the z offset (the locator's hole height against
the hole's top). ``teacher``: the scripted heuristic with a per-episode belief error of the hole
(``expert_error``, std per axis, as the DAgger teacher's) drives the env: outcomes and the steps its
completions took. Seeds 1000 on (no training or held-out episode's). ``trace``: any policy checkpoint drives
the env on held-out seeds (2 000 000 on, mean action) with the heuristic labelling each step (DAgger's
teacher, ``expert="labels"``): per step the tip in the hole frame p_HE (mm; the plant's truth), the policy's
Δx and the teacher's (mm), and the step's peak contact force (N); then how the episode ended, the stage it
had reached and the stop. Where a clone and its teacher part, and where the peg is when the arm stops.
"""

import argparse
import collections
import json

import numpy as np
import torch

from vt_drake.policies.torch_policy import load_policy
from vt_drake.rl.env import PegInsertionEnv


def locator_errors(policy: str, scenario: str, episodes: int, max_steps: int) -> list[dict]:
    network, _, kind = load_policy(policy)
    if kind != "representation_located":
        raise ValueError(f"{policy}: observation {kind!r}, not representation_located")
    env = PegInsertionEnv(scenario, checkpoint=policy, observation=kind, max_steps=max_steps)
    z = env.observation_space.shape[0] - 12  # then p_WE − p̂_WH, v_WE, F/T
    rows = []
    for i in range(episodes):
        observation, _ = env.reset(seed=2_000_000 + i)
        errors, done = [], False
        while not done:
            p_HE = np.asarray(env.station_output("task.peg_in_hole")[:3])
            errors.append(1000 * np.hypot(*(observation[z : z + 2] - p_HE[:2])))
            dz = 1000 * (observation[z + 2] - p_HE[2])
            with torch.no_grad():
                action = network.act(observation, None)
            observation, _, terminated, truncated, info = env.step(action.astype(np.float32))
            done = terminated or truncated
        rows.append(
            {
                "seed": 2_000_000 + i,
                "outcome": info["outcome"],
                "xy_first_mm": round(float(errors[0]), 2),
                "xy_median_mm": round(float(np.median(errors)), 2),
                "xy_p90_mm": round(float(np.percentile(errors, 90)), 2),
                "z_offset_mm": round(float(dz), 2),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return rows


def teacher_outcomes(scenario: str, error: float, episodes: int, max_steps: int) -> dict:
    env = PegInsertionEnv(
        scenario, max_steps=max_steps, observation="state", expert="drives", expert_error=error, end_at_completion=True
    )
    outcomes, steps = collections.Counter(), []
    for i in range(episodes):
        env.reset(seed=1000 + i)
        done, n = False, 0
        while not done:
            _, _, terminated, truncated, info = env.step(np.zeros(3, np.float32))
            done, n = terminated or truncated, n + 1
        outcomes[info["outcome"]] += 1
        if info["outcome"] == "completed":
            steps.append(n)
        print(i, info["outcome"], n, flush=True)
    quantiles = np.percentile(steps, [50, 90]).tolist() if steps else None
    return {"outcomes": dict(outcomes), "completion_steps_median_p90": quantiles}


def trace(policy: str, scenario: str, episodes: int, max_steps: int) -> None:
    network, _, kind = load_policy(policy)
    env = PegInsertionEnv(scenario, checkpoint=policy, observation=kind, max_steps=max_steps, expert="labels")
    for i in range(episodes):
        observation, _ = env.reset(seed=2_000_000 + i)
        done, k = False, 0
        while not done:
            p_HE = 1000 * np.asarray(env.station_output("task.peg_in_hole")[:3])
            with torch.no_grad():
                action = network.act(observation, None)
            observation, _, terminated, truncated, info = env.step(action.astype(np.float32))
            done, k = terminated or truncated, k + 1
            force = float(env.station_output("task.step_peak_contact_force")[0])
            teacher = 1000 * info["expert_action"]
            actions = f"policy {np.round(1000 * action, 1)}  teacher {np.round(teacher, 1)}"
            print(f"{k:3d} p_HE {np.round(p_HE, 1)} mm  {actions}  {force:6.1f} N")
        ended = f"{info['outcome']} (stage {info['stage']}) after {k} steps, stop {info.get('stop')}"
        print(f"seed {2_000_000 + i}: {ended}", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("what", choices=("locator", "teacher", "trace"))
    parser.add_argument("--policy", help="locator: a representation_located policy checkpoint; trace: any policy")
    parser.add_argument("--scenario", default="square_1mm")
    parser.add_argument("--error", type=float, default=0.003, help="teacher: belief error std (m, per axis)")
    parser.add_argument("--episodes", type=int, default=None, help="default: 5 (locator), 12 (teacher)")
    parser.add_argument("--max-steps", type=int, default=None, help="default: 200 (locator), 400 (teacher)")
    args = parser.parse_args()
    if args.what == "trace":
        if not args.policy:
            parser.error("trace needs --policy")
        trace(args.policy, args.scenario, args.episodes or 5, args.max_steps or 500)
    elif args.what == "locator":
        if not args.policy:
            parser.error("locator needs --policy")
        rows = locator_errors(args.policy, args.scenario, args.episodes or 5, args.max_steps or 200)
        median = np.median([r["xy_median_mm"] for r in rows])
        print(f"{args.policy}: xy error along its episodes, median of the episodes' medians {median:.1f} mm")
    else:
        summary = teacher_outcomes(args.scenario, args.error, args.episodes or 12, args.max_steps or 400)
        print(f"{args.scenario}, belief error {args.error * 1000:g} mm, {args.max_steps or 400} steps: {summary}")


if __name__ == "__main__":
    main()
