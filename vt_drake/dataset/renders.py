"""Render-only samples: the camera's image of a random box and arm pose, and the plant's truth of where the hole is.

No dynamics: each sample draws the box pose and a peg-tip position from the
scenario's distributions (the tip's from ``region`` instead of the start box,
so that the samples cover every height the peg passes through on its way to
the hole), solves the arm's posture and renders. 24k samples take about 4 min
on this machine's 2 cores, against hours to log as many box positions. They
train the hole locator (``learning.locator``).

Per sample: ``image`` (128×128×3 uint8, ``camera.rgb``), ``p_WE`` (the tip, m,
W) and ``p_WH`` (the hole's top centre, m, W: p_WE − R_WH p_HE with
R_WH = R_WE R_HEᵀ, from ``task.peg_in_hole`` and ``robot.ee_pose``).
"""

import dataclasses

import numpy as np

from vt_drake.cluster import connect, run

CHUNK = 500  # samples per task


def _chunk(job: tuple) -> dict:
    from pydrake.common import RandomGenerator
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.common.schema import UniformVector
    from pydrake.math import RotationMatrix

    from vt_drake.scenario import load_scenario_string
    from vt_drake.station import build_station

    scenario_yaml, low, high, seeds = job
    scenario = load_scenario_string(scenario_yaml)
    robot = dataclasses.replace(scenario.robot, initial_ee_position=UniformVector[3](min=low, max=high))
    station = build_station(dataclasses.replace(scenario, robot=robot))
    context = station.diagram.CreateDefaultContext()
    station.diagram.GetInputPort("policy.action").FixValue(context, np.zeros(3))
    port = station.diagram.GetOutputPort
    images, tips, holes = [], [], []
    for seed in seeds:
        try:
            station.sample_initial_state(context, RandomGenerator(seed))
        except RuntimeError:  # no posture reaches this tip position: skip the seed
            continue
        pose, peg_in_hole = port("robot.ee_pose").Eval(context), port("task.peg_in_hole").Eval(context)
        R_WE, R_HE = (RotationMatrix(Quaternion(np.asarray(q, dtype=float))) for q in (pose[3:7], peg_in_hole[3:7]))
        images.append(np.array(port("camera.rgb").Eval(context).data)[..., :3])
        tips.append(pose[:3])
        holes.append(pose[:3] - (R_WE @ R_HE.inverse()).multiply(np.asarray(peg_in_hole[:3], dtype=float)))
    return {
        "image": np.array(images, dtype=np.uint8).reshape(-1, 128, 128, 3),
        "p_WE": np.array(tips, dtype=np.float32).reshape(-1, 3),
        "p_WH": np.array(holes, dtype=np.float32).reshape(-1, 3),
    }


def render_samples(scenario_yaml: str, low, high, count: int, seed: int, workers: int | None = None) -> dict:
    """``count`` seeds from ``seed`` on (a seed whose tip position no posture reaches is skipped), the tip
    uniform in the box [low, high] (m, W); as Ray tasks of ``CHUNK`` seeds, in seed order."""
    in_flight = connect(None, workers)
    seeds = [range(s, min(s + CHUNK, seed + count)) for s in range(seed, seed + count, CHUNK)]
    jobs = [(scenario_yaml, list(low), list(high), chunk) for chunk in seeds]
    done = {job[3].start: result for job, result in run(_chunk, jobs, in_flight)}
    parts = [done[start] for start in sorted(done)]
    return {key: np.concatenate([part[key] for part in parts]) for key in ("image", "p_WE", "p_WH")}
