"""The heuristic's outcome table (README's tables): seeded closed-loop episodes per shape, and the table.

``episode`` runs one (a Ray task of ``sims/heuristic_table.py``, ``vt-heuristic-table``, and of
``benchmarks/bench_cluster.py``); ``table`` is the Markdown table of their rows.
"""

import time

import numpy as np

from vt_drake.closed_loop import run_episode, shared_loop
from vt_drake.scenario import dump_scenario, load_scenario, with_clearance
from vt_drake.systems.task_reward import OUTCOMES


def belief_offset(seed: int, distance: float) -> np.ndarray:
    """The heuristic's error of the believed hole centre (m, H's xy): ``distance`` in a seeded direction."""
    angle = np.random.default_rng([seed, 7]).uniform(0.0, 2.0 * np.pi)
    return distance * np.array([np.cos(angle), np.sin(angle)])


def episode(item: tuple) -> dict:
    """One seeded episode (a Ray task): item = (shape, seed, clearance, policy, belief error, settle)."""
    shape, seed, clearance, policy, belief_error, settle = item
    scenario = with_clearance(load_scenario(shape), clearance)
    start = time.perf_counter()
    if belief_error and policy != "heuristic":
        raise ValueError(f"--belief-error applies to the heuristic policy, not {policy!r}")
    loop = shared_loop(dump_scenario(scenario), policy)  # built once per worker, shape and policy

    def configure(root_context):
        if policy == "heuristic":
            loop.policy.set_belief_error(root_context, belief_offset(seed, belief_error))

    result = run_episode(loop, seed, scenario.duration, settle=settle, configure=configure)
    period = scenario.control.policy_period
    return {
        "shape": shape,
        "seed": seed,
        "outcome": result.outcome,  # the furthest stage, or "stopped" (a protective stop ended the episode)
        "stage": result.stage.name.lower(),
        "stop": result.stop,
        "steps": result.steps if result.completion_time is None else round(result.completion_time / period),
        "peak_external_torque": [round(float(t), 2) for t in result.peak_external_torque],
        "normalized_reward": round(result.normalized_reward, 4),
        "peak_contact_force": round(result.peak_contact_force, 2),
        "saturation_share": round(result.saturation_share, 5),
        "simulated_s": round(result.final_time, 3),
        "wall_s": round(time.perf_counter() - start, 2),
    }


def table(rows: list[dict], shapes) -> str:
    stages = list(OUTCOMES)
    extra = ["mean steps", "peak force median (N)", "peak force max (N)", "saturated samples"]
    lines = ["| shape | " + " | ".join(stages + extra) + " |", "|---" * (len(stages) + len(extra) + 1) + "|"]
    for shape in shapes:
        mine = [r for r in rows if r["shape"] == shape]
        counts = [sum(r["outcome"] == s for r in mine) for s in stages]
        peaks = [r["peak_contact_force"] for r in mine]
        steps = sum(r["steps"] for r in mine)
        saturated = sum(r["saturation_share"] * r["simulated_s"] for r in mine) / sum(r["simulated_s"] for r in mine)
        lines.append(
            f"| {shape} | "
            + " | ".join(f"{c}/{len(mine)}" for c in counts)
            + f" | {steps / len(mine):.0f} | {np.median(peaks):.0f} | {max(peaks):.0f} | {100 * saturated:.2f} % |"
        )
    return "\n".join(lines)
