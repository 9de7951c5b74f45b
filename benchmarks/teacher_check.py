"""The heuristic as a teacher on z's hole head: its outcomes driving the env, per search mode.

  python benchmarks/teacher_check.py --search clock offset --scenario square_1mm --episodes 12

The heuristic believes the hole where the representation's hole head places it from the episode's first
observation (``PegInsertionEnv(expert="drives", expert_belief="head")``), with the hole policy's teacher
settings (``label_aligned`` 2 mm, ``slow_zone`` 8 mm: results/hole/policy-zhole-head-lead-slow8/) and each
``heuristic.search`` mode; episodes from env seeds 1000, 1001, ... of ``--max-steps`` steps, ending at the
completion. ``--evaluation-seed N`` runs the evaluation's episodes N, N+1, ... instead (e.g. the validation
set's 5 x 10^6, at 500 steps: the ceiling of a clone of this teacher): the heuristic's episodes, or with
``--deployed`` a learned policy's (its loop draws the box pose and the start after its noise source's
number: ``ClosedLoop.reset``). Prints the outcomes and the median steps per mode, the head's error at the
start (mm) of the completed episodes and of the others, and how far its per-step estimate of the hole (what
``representation_head_lead`` shows a student) is from the teacher's belief (the first observation's
estimate, what ``representation_head_first_lead`` holds), per stage: median and 90th percentile over the
steps, in mm (results/belief/README.md).

With ``--student POLICY`` (a cloned ``policy.pt`` on a head observation) the student drives with its mean
action and the teacher labels each step (``expert="labels"``), as in a DAgger round, on the student's own
evaluation episodes: it prints each episode's outcome and steps, the head's error and the search's reach
(the command's target's largest distance from the believed hole while touched: a search that stalls short
of the head's error cannot find the hole), and per stage the median distance between the student's action
and the teacher's label (mm a step), where the student leaves its teacher. ``--trace CSV`` writes every
step: the tip's and the command's target's distance from the believed hole and the tip's from the true one
(mm), the tip's height over the hole (mm), the newest F/T force z (N), the action and the label (mm);
``--episode I [I ...]`` runs those episode indices only.
"""

import argparse
import collections
import csv
import dataclasses

import numpy as np
import torch

from vt_drake.policies.observation import z_size
from vt_drake.policies.torch_policy import load_policy
from vt_drake.rl.env import PegInsertionEnv
from vt_drake.scenario import SEARCHES, load_scenario


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--search", nargs="+", choices=SEARCHES, default=list(SEARCHES))
    parser.add_argument("--scenario", default="square_1mm")
    parser.add_argument("--representation", default="results/hole/representation-hole.pt")
    parser.add_argument("--episodes", type=int, default=12)
    parser.add_argument("--max-steps", type=int, default=200)
    parser.add_argument("--evaluation-seed", type=int, help="episode seeds from here; else env seeds 1000+")
    parser.add_argument("--student", help="a policy.pt that drives, the teacher labelling")
    parser.add_argument(
        "--deployed",
        action="store_true",
        help="with --evaluation-seed: a learned policy's episodes, not the heuristic's (always with --student)",
    )
    parser.add_argument("--pitch", type=float, help="heuristic.spiral_pitch (m; default the scenario's)")
    parser.add_argument("--speed", type=float, help="heuristic.spiral_speed (m a step; default the scenario's)")
    parser.add_argument("--episode", type=int, nargs="+", help="these episode indices only (default: all)")
    parser.add_argument("--trace", help="a CSV of every step (the columns: TRACE)")
    args = parser.parse_args()
    base = load_scenario(args.scenario)
    student, observation_kind = None, "representation_head_lead"
    if args.student:
        student, _, observation_kind = load_policy(args.student)
    for search in args.search:
        heuristic = dataclasses.replace(base.heuristic, search=search, label_aligned=0.002, slow_zone=0.008)
        if args.pitch:
            heuristic = dataclasses.replace(heuristic, spiral_pitch=args.pitch)
        if args.speed:
            heuristic = dataclasses.replace(heuristic, spiral_speed=args.speed)
        env = PegInsertionEnv(
            dataclasses.replace(base, heuristic=heuristic),
            args.representation,
            max_steps=args.max_steps,
            observation=observation_kind,
            end_at_completion=True,
            expert="drives" if student is None else "labels",
            expert_belief="head",
        )
        outcomes, steps, drift = collections.Counter(), [], collections.defaultdict(list)
        start_error = collections.defaultdict(list)  # mm, by whether the episode completed
        apart_from_label = collections.defaultdict(list)  # mm a step, by stage: the student's action from the label
        trace = csv.writer(open(args.trace, "w", newline="")) if args.trace else None
        if trace:
            trace.writerow(("search", "episode", *TRACE))
        for episode in args.episode or range(args.episodes):
            if args.evaluation_seed is None:
                observation, _ = env.reset(seed=1000 + episode)
            else:
                seed = args.evaluation_seed + episode
                observation, _ = env.reset(options={"episode_seed": seed, "deployed": args.deployed or bool(student)})
            first, error = hole(env, observation), 1000 * np.linalg.norm(env.head_belief_error())
            reach = 0.0  # mm, the command's target's largest distance from the believed hole while touched
            while True:
                action = np.zeros(3)  # the heuristic drives, or labels the student's action
                if student is not None:
                    with torch.no_grad():
                        action = student.act(observation, None)
                observation, _, terminated, truncated, info = env.step(action.astype(np.float32))
                if student is not None:
                    apart_from_label[info["stage"]].append(1000 * np.linalg.norm(action - info["expert_action"]))
                drift[info["stage"]].append(1000 * np.linalg.norm(hole(env, observation) - first))
                if info["stage"] == "touched":
                    target = np.asarray(env.station_output("control.target"))[:2]
                    reach = max(reach, 1000 * np.linalg.norm(target - first))
                if trace:
                    trace.writerow((search, episode, *traced(env, observation, first, action, info)))
                if terminated or truncated:
                    break
            outcomes[info["outcome"]] += 1
            steps.append(info["steps"])
            start_error[info["outcome"] == "completed"].append(error)
            if student is not None:
                print(
                    f"  episode {episode}: {info['outcome']} in {info['steps']} steps; the head's error {error:.1f} mm,"
                    f" the search's reach {reach:.1f} mm",
                    flush=True,
                )
        print(f"{search}: {dict(outcomes)}, median steps {int(np.median(steps))}", flush=True)
        for completed, mm in sorted(start_error.items(), reverse=True):
            which = "completed" if completed else "the others"
            print(f"  the head's error at the start, {which}: {np.round(sorted(mm), 1).tolist()} mm", flush=True)
        apart = {stage: f"{np.median(mm):.1f}/{np.percentile(mm, 90):.1f}" for stage, mm in drift.items()}
        print(f"  the per-step head from the teacher's belief (mm, median/90 %, by stage): {apart}", flush=True)
        if student is not None:
            apart = {
                stage: f"{np.median(mm):.2f}/{np.percentile(mm, 90):.2f}" for stage, mm in apart_from_label.items()
            }
            print(f"  the student's action from the teacher's label (mm, median/90 %, by stage): {apart}", flush=True)


TRACE = ("step", "stage", "tip_from_belief", "target_from_belief", "tip_from_hole", "tip_height", "force_z")
TRACE += ("action_x", "action_y", "label_x", "label_y")


def traced(env, observation, belief, action, info) -> tuple:
    """The trace's row (``TRACE``) of the step just taken: mm and N, rounded."""
    tip = np.asarray(env.station_output("robot.ee_pose"))[:2]
    target = np.asarray(env.station_output("control.target"))[:2]
    p_HE = np.asarray(env.station_output("task.peg_in_hole"))[:3]
    force_z = observation[z_size(env.observation_kind, env.encoder) + 8]
    label = info.get("expert_action", np.zeros(3))[:2]
    mm = 1000 * np.array([*[np.linalg.norm(p - belief) for p in (tip, target)], np.linalg.norm(p_HE[:2]), p_HE[2]])
    values = [*mm, force_z, *(1000 * np.asarray(action[:2])), *(1000 * label)]
    return (info["steps"], info["stage"], *np.round(values, 3))


def hole(env, observation) -> np.ndarray:
    """The hole's xy (m, W) that the observation shows: the tip less its offset from the head's hole."""
    z = z_size(env.observation_kind, env.encoder)
    offset = observation[z : z + 2]
    return np.asarray(env.station_output("robot.ee_pose"))[:2] - offset


if __name__ == "__main__":
    main()
