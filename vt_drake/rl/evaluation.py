"""Evaluation of a policy over seeded episodes: the paper's normalised reward (mean, std), outcome shares,
and what reaching them took.

``evaluate_policy`` runs a saved policy (``policy.pt``, as the ``TorchPolicy``
system) or the heuristic in the closed loop, the way it is deployed, and also reports the peak
contact force on the peg (plant ground truth) and the share of saturated
torque commands; ``evaluate_network`` runs the same network on a
``PegInsertionEnv`` (what training's periodic evaluation uses, not a reported figure).

The evaluation protocol of every table (``PROTOCOLS``; ``vt-evaluate --protocol report``): 50 episodes a
seed set of at most 500 policy steps to complete; after a completion the policy stays in control for
``HOLD`` s more (past the horizon if need be), and a protective stop anywhere, the hold included, makes
the episode ``stopped``, never ``completed``; the mean action is the headline, the stochastic policy
(``--stochastic``) beside it. Recipes are chosen on the ``validation`` set alone; the three ``report``
sets are seen by no choice. Pooled figures (``pool``, ``pool_training_seeds``) give the Wilson interval
over episodes and, over a row's training seeds, each seed's rate with a t-interval of their mean. The
normalised reward counts the horizon's steps, each after the completion at the completion reward
(``task_reward.normalized_return``, the paper's convention).
"""

import collections
import dataclasses
import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from vt_drake.systems.task_reward import OUTCOMES

HOLD = 2.0  # s the policy stays in control after a completion (before the protocol: 1 s, "settle")


@dataclasses.dataclass(frozen=True)
class Protocol:
    """The seed sets and lengths of one kind of evaluation (``PROTOCOLS``)."""

    name: str
    seeds: tuple[int, ...]  # the first seed of each set of ``episodes`` consecutive seeds
    episodes: int = 50
    max_steps: int = 500  # policy steps (25 s) to complete
    hold: float = HOLD


# Seeds disjoint from every other use: demonstrations, DAgger and TRPO episodes are hashed from (training
# seed, worker, episode) (rl.env.episode_seed); training's periodic evaluations start at 10^6, renders at
# 10^7 x the locator's seed, the heuristic tables at 0; the sets of 2-4 x 10^6 scored recipes before the
# protocol existed and are neither validation nor report sets.
PROTOCOLS = {
    "validation": Protocol("validation", (5_000_000,)),  # every choice of recipe, variant or checkpoint
    "report": Protocol("report", (6_000_000, 7_000_000, 8_000_000)),  # tables only; no choice looks at them
}
# Named perturbations of ``vt-evaluate --perturb`` (scenario.perturbations YAML, merged into the scenario).
PERTURBATIONS = {
    "occlusion": "occlusion: {period: 2.0, duration: 0.5, phase: 1.0}",
    "push": "push: {body: peg, force: 20.0, duration: 0.2, period: 3.0, phase: 1.5}",
    # F/T noise about a 6-axis sensor's (and a bias drifting about 1 N over an episode), 0.2 mm of
    # position noise, 4 intensity levels on the image.
    "noise": "noise: {ft_std: [0.5, 0.5, 0.5, 0.02, 0.02, 0.02], ft_drift: [0.2, 0.2, 0.2, 0.005, 0.005, 0.005], "
    "position_std: 0.0002, velocity_std: 0.002, image_std: 4.0}",
}
PERTURBATIONS["all"] = "\n".join(PERTURBATIONS.values())


def perturbed(scenario, name: str):
    """``scenario`` with the named perturbations (``PERTURBATIONS``) switched on."""
    from pydrake.common.yaml import yaml_load_typed

    from vt_drake.scenario import PerturbationConfig, validate

    if name not in PERTURBATIONS:
        raise ValueError(f"perturbation {name!r}: expected one of {sorted(PERTURBATIONS)}")
    config = yaml_load_typed(schema=PerturbationConfig, data=PERTURBATIONS[name])
    return validate(dataclasses.replace(scenario, perturbations=config))


def summarise(rewards, outcomes) -> dict:
    """Normalised episode rewards and outcomes (``task_reward.OUTCOMES``: a stage's name, or ``stopped``)
    -> mean, std and the share of each outcome."""
    shares = {o: outcomes.count(o) / len(outcomes) for o in OUTCOMES}
    return {
        "normalized_reward_mean": float(np.mean(rewards)),
        "normalized_reward_std": float(np.std(rewards)),
        **shares,
    }


def wilson_interval(count: int, total: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval (95 % at z = 1.96) of a share ``count`` / ``total`` of independent episodes."""
    if total <= 0:
        raise ValueError(f"wilson_interval: total {total} must be positive")
    p = count / total
    centre = (p + z * z / (2 * total)) / (1 + z * z / total)
    half = z * np.sqrt(p * (1 - p) / total + z * z / (4 * total * total)) / (1 + z * z / total)
    return float(max(centre - half, 0.0)), float(min(centre + half, 1.0))


# Student's t 0.975 quantiles by degrees of freedom (the 95 % two-sided interval of a mean of n = df + 1).
T_975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262, 10: 2.228}


def t_interval(values, z: float = 1.96) -> tuple[float, float]:
    """The 95 % t-interval of the mean of ``values`` (at least two; beyond 10 degrees of freedom the
    quantile's Cornish-Fisher expansion, within 0.002 of the exact one), clipped to [0, 1] as the
    values are shares."""
    values = np.asarray(values, float)
    if len(values) < 2:
        raise ValueError(f"t_interval: {len(values)} value(s); an interval over seeds needs two at least")
    df = len(values) - 1
    t = T_975.get(df, z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df * df))
    half = t * values.std(ddof=1) / np.sqrt(len(values))
    return float(max(values.mean() - half, 0.0)), float(min(values.mean() + half, 1.0))


def pool_training_seeds(runs: dict) -> dict:
    """A table row over its training seeds (``runs``: training seed: that seed's ``evaluate_policy``
    results, one per seed set): ``pool`` of every episode (Wilson intervals over episodes, which take the
    seeds' episodes as independent) and ``training_seeds``: each seed's episodes and each outcome's share,
    and per outcome the seeds' mean with its t-interval over seeds (``t_interval``; None with one seed),
    which carries how much the recipe's result varies from one training to the next."""
    if not runs:
        raise ValueError("pool_training_seeds: no training seed")
    per_seed = {str(seed): pool(results) for seed, results in runs.items()}
    shares = {o: [p[o] for p in per_seed.values()] for o in OUTCOMES}
    return {
        **pool([r for results in runs.values() for r in results]),
        "training_seeds": {
            "seeds": {seed: {"episodes": p["episodes"], **{o: p[o] for o in OUTCOMES}} for seed, p in per_seed.items()},
            **{
                o: {"mean": float(np.mean(v)), "t_interval": t_interval(v) if len(v) > 1 else None}
                for o, v in shares.items()
            },
        },
    }


def pool(results: list[dict]) -> dict:
    """``evaluate_policy`` results of several seed sets as one: every episode counted once (``per_episode``),
    each outcome's share with its 95 % interval (``wilson_interval``, ``<outcome>_interval``), the peak
    contact force's median and max, the mean steps to completion, what the stopped episodes had reached
    (``stopped_stages``: stage: count) and which joint stopped them (``stopped_joints``: "joint J": count),
    and each set's shares beside them."""
    episodes = [e for r in results for e in r["per_episode"]]
    outcomes = [e["outcome"] for e in episodes]
    stopped = [e for e in episodes if e["outcome"] == "stopped"]
    peaks = [e["peak_contact_force"] for e in episodes]
    steps = [e["completion_steps"] for e in episodes if e["outcome"] == "completed"]
    return {
        **summarise([e["normalized_reward"] for e in episodes], outcomes),
        "episodes": len(episodes),
        **{f"{o}_interval": wilson_interval(outcomes.count(o), len(episodes)) for o in OUTCOMES},
        "peak_contact_force_median": float(np.median(peaks)),
        "peak_contact_force_max": float(np.max(peaks)),
        "saturation_share": float(np.mean([e["saturation_share"] for e in episodes])),
        "completion_steps_mean": float(np.mean(steps)) if steps else None,
        "stopped_stages": dict(collections.Counter(e["stage"] for e in stopped).most_common()),
        "stopped_joints": dict(collections.Counter(e["stop"].split(":")[0] for e in stopped).most_common()),
        "sets": [{o: r[o] for o in OUTCOMES} | {"first_seed": r["per_episode"][0]["seed"]} for r in results],
        "per_episode": episodes,
    }


def held(record: dict, hold: float) -> str:
    """The outcome ``record`` (a ``protocol_episode`` record, run with a hold of at least ``hold`` s) would
    have had with the policy held in control ``hold`` s after its completion: a stop after that is not
    seen. The simulation is deterministic, so a shorter hold runs the same episode up to its end."""
    done, stop = record.get("completion_time"), record.get("stop_time")
    if record["outcome"] == "stopped" and done is not None and stop > done + hold + 1e-9:
        return "completed"
    return record["outcome"]


def evaluate_network(network, env, episodes: int, seed: int, deterministic: bool, forces: bool = False) -> dict:
    """``summarise`` over seeded episodes of a ``PolicyNetwork`` on an (unwrapped) ``PegInsertionEnv``:
    the mean action, or mean + std · N(0, 1) drawn from ``seed + i``. With ``forces`` also the median and
    largest peak contact force (N, plant ground truth, up to each episode's end), the mean steps of
    the completed episodes (None: none), as ``evaluate_policy`` reports them, and ``per_episode``."""
    rewards, outcomes, peaks, completion_steps, records = [], [], [], [], []
    for i in range(episodes):
        observation, info = env.reset(seed=seed + i)
        rng = np.random.default_rng(seed + i)
        done, steps = False, 0
        while not done:
            with torch.no_grad():
                action = network.act(observation, None if deterministic else rng.standard_normal(3))
            observation, _, terminated, truncated, info = env.step(action.astype(np.float32))
            done, steps = terminated or truncated, steps + 1
        rewards.append(info["normalized_reward"])
        outcomes.append(info["outcome"])
        peaks.append(float(env.station_output("task.peak_contact_force")[0]))
        if info["outcome"] == "completed":
            completion_steps.append(steps)
        torque = env.station_output("task.peak_external_torque")
        records.append(
            episode_record(seed + i, info["outcome"], info["stage"], steps, peaks[-1], torque, info.get("stop"))
        )
    summary = summarise(rewards, outcomes)
    if forces:
        summary["peak_contact_force_median"] = float(np.median(peaks))
        summary["peak_contact_force_max"] = float(np.max(peaks))
        summary["completion_steps_mean"] = float(np.mean(completion_steps)) if completion_steps else None
        summary["per_episode"] = records
    return summary


def episode_record(seed, outcome, stage, steps, peak_force, peak_torque, stop, **more) -> dict:
    """One evaluation episode as every evaluation output lists it (``per_episode``), so that a table can be
    recomputed under another limit without rerunning: seed, outcome, furthest stage, policy steps, peak
    net contact force (N) and peak |external torque| per joint (N·m, plant ground truth), stop reason."""
    return {
        "seed": int(seed),
        "outcome": outcome,
        "stage": stage,
        "steps": int(steps),
        "peak_contact_force": float(peak_force),  # unrounded: summaries are computed from these
        "peak_external_torque": [round(float(t), 3) for t in peak_torque],
        "stop": stop,
        **more,
    }


def _shipped(policy):
    """What a task needs of ``policy``: a name, or a checkpoint's bytes (through Ray's object store, so
    that workers on any node have it, with no shared file system) under their SHA-256."""
    if not str(policy).endswith(".pt"):
        return str(policy)
    import ray

    data = Path(policy).read_bytes()
    return hashlib.sha256(data).hexdigest(), ray.put(data)


def private_folder() -> Path:
    """This user's folder for evaluation's checkpoint copies: ``vt-drake-<uid>`` in the system temp folder,
    made with mode 0700. One that exists must be a real folder (not a link) owned by this user that no one
    else can write, else the error names it: a folder planted by another user is never used."""
    import stat

    folder = Path(tempfile.gettempdir()) / f"vt-drake-{os.getuid()}"
    try:
        folder.mkdir(mode=0o700)
    except FileExistsError:
        info = os.lstat(folder)
        if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o022:
            raise ValueError(
                f"{folder}: not a private folder of this user (a link, another owner, or writable by others)"
            ) from None
    return folder


def _local(policy) -> str:
    """A worker's name or file for a ``_shipped`` policy: the checkpoint written once per node into
    ``private_folder``, and checked against its SHA-256 before every use (a stale or altered file is
    written again)."""
    if isinstance(policy, str):
        return policy
    import ray

    digest, data = policy
    path = private_folder() / f"vt-policy-{digest}.pt"
    if not path.exists() or hashlib.sha256(path.read_bytes()).hexdigest() != digest:
        partial = path.with_name(f"{path.name}.{os.getpid()}.partial")
        partial.write_bytes(ray.get(data))
        os.replace(partial, path)
    return str(path)


def _episode(item) -> dict:
    """One seeded evaluation episode (a Ray task): item = (``_shipped`` policy, scenario YAML, seed, max
    steps, stochastic, locator memory, hold)."""
    from vt_drake.closed_loop import shared_loop

    policy, text, seed, max_steps, stochastic, locator_memory, hold = item
    loop = shared_loop(text, _local(policy), stochastic, locator_memory=locator_memory)  # built once per worker
    return protocol_episode(loop, seed, max_steps, hold)


def protocol_episode(loop, seed: int, max_steps: int, hold: float = HOLD) -> dict:
    """One evaluation episode of ``loop`` (a ``ClosedLoop``) as the protocol runs it: at most ``max_steps``
    policy steps to complete, then ``hold`` s more with the policy in control (``run_episode``'s settle);
    a protective stop at any time makes it ``stopped``. -> ``episode_record`` with the normalised reward,
    saturated share, policy steps to the completion (None: not completed), and the times (s) of the
    completion and of a stop (None: none), which give the outcome under any shorter hold (``held``)."""
    from vt_drake.closed_loop import run_episode

    scenario = loop.station.scenario
    result = run_episode(loop, seed, max_steps * scenario.control.policy_period, settle=hold)
    period = scenario.control.policy_period
    completion = result.completion_time / period if result.outcome == "completed" else None
    return episode_record(
        seed,
        result.outcome,
        result.stage.name.lower(),
        result.steps,
        result.peak_contact_force,
        result.peak_external_torque,
        result.stop,
        normalized_reward=result.normalized_reward,
        saturation_share=result.saturation_share,
        completion_steps=completion,
        completion_time=result.completion_time,
        stop_time=result.stop_time,
    )


def evaluate_policy(
    policy,
    scenario,
    episodes: int,
    seed: int,
    max_steps: int,
    stochastic: bool = False,
    progress: bool = False,
    address: str | None = None,
    locator_memory: int | None = None,
    hold: float = HOLD,
) -> dict:
    """``summarise`` over episodes seed, seed+1, ... of a policy in the closed loop (a ``policy.pt``, or a
    name of ``policies.make_policy``: ``heuristic``, ``random``, ``learned``), each run by
    ``protocol_episode`` (``hold`` s in control after a completion), with the
    median and largest peak contact force (N, the hold included: the landing and the bottom count), the
    mean saturated share, the mean policy steps to completion (over the completed episodes; None: none) and
    ``per_episode`` (``episode_record``: the outcome and what it took, per seed).
    Each episode is a Ray task (``vt_drake.cluster``: this machine's cores, or the cluster at ``address``); a
    checkpoint travels to the workers with the tasks; ``locator_memory`` is ``load_checkpoint``'s."""
    from vt_drake.cluster import connect, run
    from vt_drake.scenario import dump_scenario

    if str(policy).endswith(".pt"):  # a missing or malformed checkpoint is named before Ray starts
        if not Path(policy).is_file():
            raise FileNotFoundError(f"policy {policy}: no such file")
        from vt_drake.policies.torch_policy import load_policy

        load_policy(policy, locator_memory)  # what each worker's TorchPolicy reads
    cpus = connect(address)
    text = dump_scenario(scenario)
    shipped = _shipped(policy)
    items = [(shipped, text, seed + i, max_steps, stochastic, locator_memory, hold) for i in range(episodes)]
    try:
        done = dict(tqdm(run(_episode, items, 2 * cpus), total=episodes, unit="episode", disable=not progress))
    finally:
        if not isinstance(shipped, str):  # this node's copy of the checkpoint (workers elsewhere keep theirs)
            (private_folder() / f"vt-policy-{shipped[0]}.pt").unlink(missing_ok=True)
    results = [done[item] for item in items]  # in seed order
    peaks = [r["peak_contact_force"] for r in results]
    completion_steps = [r["completion_steps"] for r in results if r["completion_steps"] is not None]
    return {
        **summarise([r["normalized_reward"] for r in results], [r["outcome"] for r in results]),
        "peak_contact_force_median": float(np.median(peaks)),
        "peak_contact_force_max": float(np.max(peaks)),
        "saturation_share": float(np.mean([r["saturation_share"] for r in results])),
        "completion_steps_mean": float(np.mean(completion_steps)) if completion_steps else None,
        "per_episode": results,
    }


def evaluation_name(
    stem: str, episodes: int, stochastic=False, perturb=None, clearance=None, memory=None, protocol=None
) -> str:
    """An evaluation's file name (no suffix): ``<stem>[-memory<K>].<kind>-<mean|stochastic>[-<episodes>]
    [-<perturb>][-<mm>mm]`` (``clearance`` in m; None: the scenario's), as ``vt-evaluate`` names it: kind
    is a ``PROTOCOLS`` name (its episode count implied) or ``evaluation`` (seeds given by hand)."""
    memory = "" if memory is None else f"-memory{memory}"
    mode = "stochastic" if stochastic else "mean"
    count = "" if protocol else f"-{episodes}"
    perturb = f"-{perturb}" if perturb else ""
    clearance = "" if clearance is None else f"-{clearance * 1000:g}mm"
    return f"{stem}{memory}.{protocol or 'evaluation'}-{mode}{count}{perturb}{clearance}"


def save_evaluations(folder, name: str, by_set: dict[int, dict[str, dict]], args: dict) -> tuple[dict, list[Path]]:
    """Writes the results of seed sets (first seed: label: ``evaluate_policy`` result; label
    ``unperturbed`` and any perturbation's) as ``<name>.json`` (one set) or ``<name>-pooled.json``
    (``pool``) and ``<name>-seed<S>.json`` each, each with ``args`` (what made it), the unperturbed result
    at the top and the others under ``perturbed``. Returns the pooled results by label (one set: that
    set's) and the files written."""
    folder, seeds = Path(folder), list(by_set)
    folder.mkdir(parents=True, exist_ok=True)
    pooled = {label: pool([by_set[seed][label] for seed in seeds]) for label in by_set[seeds[0]]}
    files = (
        [(f"{name}.json", by_set[seeds[0]], seeds[0])] if len(seeds) == 1 else [(f"{name}-pooled.json", pooled, seeds)]
    )
    files += [(f"{name}-seed{seed}.json", by_set[seed], seed) for seed in seeds if len(seeds) > 1]
    for file, results, seed in files:
        others = {label: result for label, result in results.items() if label != "unperturbed"}
        text = json.dumps({"args": {**args, "seed": seed}, **results["unperturbed"], "perturbed": others}, indent=1)
        (folder / file).write_text(text)
    return (pooled if len(seeds) > 1 else by_set[seeds[0]]), [folder / file for file, _, _ in files]
