"""The figures of the README's "Control" section, from the plant's ground truth, in one run.

  python benchmarks/station_fidelity.py

1. full-size steps (1 cm once, and ten times) in x and z from the corners of the start box,
   the box out of the way: travel after 0.25 s / 1 s, cross-axis error, rotation, peak
   torque over the limits, saturated share; and the start-up with zero action;
2. a press on the box top (3 mm/step down, 30 mm from the hole) at the default friction:
   the drift after contact, the press force and how far the peg sinks;
3. the same press 2 mm off-centre at 2 mm clearance: whether the rim pushes the peg in.
"""

import dataclasses

import numpy as np

from vt_drake.policies.base import ActionSequencePolicy
from vt_drake.probes import box_top, fixed_scenario, run_logged
from vt_drake.scenario import SafetyConfig, load_scenario

CORNERS = [[0.52, -0.12, 0.14], [0.68, 0.12, 0.2], [0.6, 0.0, 0.17], [0.68, -0.12, 0.14]]
EFFORT = np.array([320, 320, 176, 176, 110, 40, 40], dtype=float)  # iiwa14.md, N·m
PORTS = ["robot.ee_pose", "control.torque", "control.saturated", "ft.wrench"]


def free_space(scenario, start, actions, duration):
    policy = ActionSequencePolicy(scenario.control.policy_period, actions)
    return run_logged(fixed_scenario(scenario, start, (0.3, 0.3)), policy, duration, PORTS)[2]


def steps(scenario):
    print("start (m)            motion   travel (mm)  cross (mm)  rot (deg)  torque/limit  saturated")
    for start in CORNERS:
        for name, direction in [("x", [1.0, 0, 0]), ("z", [0, 0, -1.0])]:
            if name == "x" and start[0] > 0.6:
                direction = [-1.0, 0, 0]  # towards the box's side: the workspace ends at x = 0.7 m
            u = np.asarray(direction)
            for count, duration in [(1, 0.25), (10, 1.0)]:
                log = free_space(scenario, start, [scenario.control.max_action * u] * count, duration)
                p, q = log["robot.ee_pose"][:, :3], log["robot.ee_pose"][:, 3:]
                moved = p[-1] - p[0]
                along = moved @ u
                rot = np.degrees(2 * np.arccos(np.clip(np.abs(q @ q[0]), 0, 1))).max()
                cross = np.linalg.norm(moved - along * u)
                print(
                    f"{start!s:20s} {count:2d} × {name}   {1000 * along:9.2f}  {1000 * cross:10.3f}"
                    f"  {rot:9.3f}  {np.max(np.abs(log['control.torque']) / EFFORT):12.2f}"
                    f"  {np.mean(log['control.saturated'][:, 0] > 0):8.1%}"
                )
        log = free_space(scenario, start, [], 0.2)
        p = log["robot.ee_pose"][:, :3]
        print(
            f"{start!s:20s} zero action: first torque/limit {np.max(np.abs(log['control.torque'][0]) / EFFORT):.2f}, "
            f"tip moves {1000 * np.max(np.linalg.norm(p - p[0], axis=1)):.3f} mm, "
            f"F/T up to {np.max(np.linalg.norm(log['ft.wrench'][:, :3], axis=1)):.2f} N in 0.2 s"
        )


def press(scenario, offset_x, label):
    start = [0.6 + offset_x, 0.0, box_top(scenario) + 0.003]
    policy = ActionSequencePolicy(scenario.control.policy_period, [[0.0, 0.0, -0.003]] * 400)
    ports = ["robot.ee_pose", "ft.wrench", "task.peak_contact_force"]
    unstopped = dataclasses.replace(scenario, safety=SafetyConfig(enabled=False))  # a 6 cm/s landing trips it
    _, _, log = run_logged(fixed_scenario(unstopped, start), policy, 1.5, ports)
    p, f = log["robot.ee_pose"][:, :3], log["ft.wrench"][:, :3]
    touched = int(np.argmax(-f[:, 2] > 1.0))
    late = slice(touched + 100, None)
    drift = np.linalg.norm(p[touched : touched + 200, :2] - p[touched, :2], axis=1).max()
    print(
        f"{label}: press {-f[late, 2].mean():.1f} N, sinks {1000 * (box_top(scenario) - p[late, 2].mean()):.3f} mm, "
        f"drift {1000 * drift:.2f} mm in the 1 s after contact, lateral force up to {np.abs(f[late, :2]).max():.2f} N, "
        f"landing peak {log['task.peak_contact_force'][-1, 0]:.0f} N, "
        f"final tip height {1000 * (p[-1, 2] - box_top(scenario)):.2f} mm"
    )


def main():
    scenario = load_scenario("square")
    steps(scenario)
    press(scenario, 0.03, "box top, 30 mm from the hole")
    press(scenario, 0.002, "2 mm off-centre at 2 mm clearance (1 mm on the rim)")


if __name__ == "__main__":
    main()
