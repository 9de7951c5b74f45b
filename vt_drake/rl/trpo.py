"""TRPO on the frozen representation (spec.md section 5), with sb3-contrib's maintained TRPO.

The policy is sb3's MlpPolicy (2 hidden layers) on an observation of
``policies.observation`` (the representation's z by default; z beside proprio;
or the privileged state, the oracle), Gaussian and stochastic while training,
in the normalised action space of ``normalised_actions``, optionally behind
sb3's ``VecNormalize`` (observation and reward normalisation, RL-zoo style).
Training runs on ``envs`` environments (worker processes when more than one),
on the scenario with ``height_gain`` as its reward shaping (the resolved
training scenario is saved as ``scenario.yaml``).

Every ``eval_every`` training episodes, ``eval_trials`` stochastic episodes of
the exported policy (``policy.pt``, exactly what ``TorchPolicy`` runs) are
evaluated on the evaluation scenario (``scenario`` as given: the paper's reward
unless it says otherwise), stopping at completion with the remaining steps
counted at the completion reward (the paper's normalised reward); a row of
``curve.csv`` each. The run is resumable: every evaluation also saves the sb3
model, the normaliser (``rl.run_state``: formats that run no code when read) and
``progress.json``; rerunning the same config continues where it stopped (with
more ``episodes``, a finished run goes on), and ``max_minutes`` ends a stage
cleanly.
"""

import dataclasses
import hashlib
import json
import time
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from pydrake.common.yaml import yaml_dump, yaml_load_typed

from vt_drake.policies.observation import OBSERVATIONS
from vt_drake.policies.torch_policy import ACTION_MAPS, PolicyNetwork, save_policy
from vt_drake.reporting import append_csv, pyplot, read_csv, write_csv
from vt_drake.rl.env import PegInsertionEnv, make_vector_env, training_env
from vt_drake.rl.evaluation import evaluate_network
from vt_drake.rl.run_state import (
    check_format,
    freeze_observation_statistics,
    load_model,
    load_normalizer,
    policy_parameters,
    save_model,
    save_normalizer,
)
from vt_drake.run_config import COUNT, NATURAL, NON_NEGATIVE, POSITIVE, SEED, guard_run, load_presets
from vt_drake.scenario import dump_scenario, load_scenario, validate


@dataclasses.dataclass
class TrpoConfig:
    scenario: str = "square"  # name or path; the evaluation scenario, and the training one but height_gain
    representation: str | None = "logs/representation/full-quick/last.pt"  # None for observation "state"
    observation: str = "representation"  # policies.observation.OBSERVATIONS
    out: str = "logs/policy"
    episodes: int = 1200  # training episodes (0 with demonstrations: the clone only, no TRPO update)
    max_steps: int = 500  # policy steps per training (and periodic evaluation) episode
    end_at_completion: bool = False  # training episodes end at completion, valued as staying (rl.env)
    height_gain: float | None = None  # training reward's reward.height_gain (1/m); None: the scenario's
    # Further training-reward settings (scenario.RewardConfig fields: force_penalty, speed_penalty, stop_reward,
    # ...), over the scenario's; the evaluation scenario keeps its own reward.
    reward: dict[str, float] = dataclasses.field(default_factory=dict)
    # The same for the training scenario's heuristic (scenario.HeuristicConfig fields): the teacher of
    # ``demonstrations`` (e.g. label_aligned, or search: offset).
    heuristic: dict[str, float | str] = dataclasses.field(default_factory=dict)
    eval_every: int = 10  # training episodes between evaluations
    eval_trials: int = 10
    n_steps: int = 2048  # environment steps per TRPO update (per env)
    batch_size: int = 128  # critic minibatch
    learning_rate: float = 1e-3  # critic
    n_critic_updates: int = 10
    gae_lambda: float = 0.95
    gamma: float = 0.99
    target_kl: float = 0.01
    log_std_init: float = 0.0  # of the normalised action: 0 is a std of max_action
    normalize: bool = False  # VecNormalize observations and rewards
    # With ``normalize``: the observations' mean and variance stay as loaded from ``init_from`` or as the
    # demonstrations set them, so TRPO changes the policy's actions only through its own steps; False: sb3's
    # running statistics, which move a cloned policy's actions as much as its first TRPO updates do.
    freeze_observation_statistics: bool = False
    hidden: int = 64
    envs: int = 1  # training environments; more than one run in worker processes, a core each
    vec_env: str = "subprocess"  # the workers: sb3's SubprocVecEnv, or "ray" (RayVecEnv: any node of a cluster)
    address: str | None = None  # the Ray cluster for vec_env "ray"; None: a local instance
    seed: int = 0
    hole_error: float = 0.0  # m: the state observation's per-episode error of the hole position (rl.env)
    action_map: str = "linear"  # normalised action -> Δx: "linear" (the paper's), "cubic", "mixed" (torch_policy)
    # A finished or stopped run's folder whose policy, critic and normaliser start this run (fine-tuning; its
    # observation, network and action map must be this run's); None: from scratch. episodes counts this run's.
    init_from: str | None = None
    # Episodes of the scripted heuristic that the policy and critic are cloned from before TRPO starts
    # (rl.demonstrations, a departure from the paper; 0: from scratch, the paper's), with ``expert_error``
    # (m) the std of the expert's per-episode belief error of the hole, and ``clone_epochs`` passes over them.
    # ``dagger`` further rounds of as many episodes, driven by the clone and labelled by the heuristic.
    # ``dagger_stochastic``: the clone drives with its exploration noise (the states TRPO will visit), not its
    # mean action. ``expert_belief`` "head": the heuristic believes the hole where the representation's hole
    # head places it from each episode's first observation (rl.env), instead of the plant's hole.
    demonstrations: int = 0
    dagger: int = 0
    dagger_stochastic: bool = False
    expert_error: float = 0.0
    expert_belief: str | None = None
    clone_epochs: int = 200
    # Demonstration episodes run as this many Ray tasks at once (the same episodes, collected in parallel).
    demonstration_workers: int = 1

    LIMITS: ClassVar[dict] = {
        **dict.fromkeys(("episodes", "demonstrations", "dagger"), NATURAL),
        **dict.fromkeys(("max_steps", "eval_every", "eval_trials", "n_steps", "batch_size", "n_critic_updates"), COUNT),
        **dict.fromkeys(("hidden", "envs", "clone_epochs", "demonstration_workers"), COUNT),
        **dict.fromkeys(("learning_rate", "target_kl"), POSITIVE),
        **dict.fromkeys(("hole_error", "expert_error"), NON_NEGATIVE),
        "seed": SEED,
        "observation": OBSERVATIONS,
        "expert_belief": ("head",),
        "action_map": tuple(sorted(ACTION_MAPS)),
        "vec_env": ("subprocess", "ray"),
    }


# Settings a resumed run may change, since they do not change its results: where it runs, and where its
# folder is (a run moved into an ablation's folder continues there).
WHERE_IT_RUNS = {"vec_env", "address", "out", "demonstration_workers"}

TRPO_PRESETS = load_presets(TrpoConfig, "policy")  # paper, zoo, small (vt_drake/presets.yaml)


def _training_scenario(config: TrpoConfig, out: Path) -> str:
    """The training scenario's file (out/scenario.yaml): ``config.scenario`` with its reward shaping and
    its heuristic's (the demonstrations' teacher's) settings."""
    scenario = load_scenario(config.scenario)
    changes = {**({"height_gain": config.height_gain} if config.height_gain is not None else {}), **config.reward}
    for section, given in (("reward", changes), ("heuristic", config.heuristic)):
        current = getattr(scenario, section)
        unknown = sorted(set(given) - {f.name for f in dataclasses.fields(current)})
        if unknown:
            kind = type(current).__name__
            raise ValueError(f"policy config {section}: {unknown} are not {section} settings (scenario.{kind})")
        try:  # the typed loader over the scenario's section: a value of the wrong type (gain: fast) is an error
            changed = yaml_load_typed(schema=type(current), data=yaml_dump(given), defaults=current)
        except (RuntimeError, ValueError) as error:
            raise ValueError(f"policy config {section} {given}: {error}") from None
        scenario = validate(dataclasses.replace(scenario, **{section: changed}))
    path = out / "scenario.yaml"
    path.write_text(dump_scenario(scenario))
    return str(path)


def export_policy(config: TrpoConfig, out) -> None:
    """``policy.pt`` of a finished run in ``out`` from what it saved (``trpo.zip``, ``vecnormalize.npz``;
    read without running code: ``rl.run_state``), with ``config.representation`` (a path from here) bundled."""
    import gymnasium as gym
    from stable_baselines3.common.policies import ActorCriticPolicy

    parameters = policy_parameters(out)
    normalizer = load_normalizer(out, None) if config.normalize else None
    first, action = parameters["mlp_extractor.policy_net.0.weight"], parameters["action_net.weight"]
    policy = ActorCriticPolicy(  # sb3's MlpPolicy as TRPO builds it, to read the saved weights into
        gym.spaces.Box(-np.inf, np.inf, (first.shape[1],), np.float32),
        gym.spaces.Box(-1.0, 1.0, (action.shape[0],), np.float32),
        lambda _: 0.0,
        net_arch=[first.shape[0], first.shape[0]],
    )
    policy.load_state_dict(parameters)
    max_action = load_scenario(config.scenario).control.max_action
    network = PolicyNetwork.from_sb3(policy, max_action, normalizer, config.action_map)
    save_policy(out / "policy.pt", config.representation, network, config.observation)


def train_policy(config: TrpoConfig, progress: bool = True, max_minutes: float | None = None) -> list[dict]:
    """Trains (or resumes) the policy; returns the evaluation curve so far. With ``max_minutes`` it stops
    after the first evaluation past that wall time (a stage), or after the first DAgger round past it
    (the curve then empty: nothing cloned yet); the rerun continues."""
    from sb3_contrib import TRPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    from tqdm import tqdm

    out, extra = Path(config.out), {}
    deadline = None if max_minutes is None else time.perf_counter() + 60 * max_minutes
    if config.representation is not None:  # a representation is its content, wherever its file is
        if not Path(config.representation).is_file():
            raise FileNotFoundError(f"policy config representation: {config.representation}: no such file")
        extra["representation_sha256"] = hashlib.sha256(Path(config.representation).read_bytes()).hexdigest()
    load_scenario(config.scenario)  # a bad scenario is named before anything is written
    if config.episodes < 0 or (config.episodes == 0 and not config.demonstrations):
        raise ValueError(f"policy config episodes {config.episodes}: expected > 0 (0 with demonstrations: the clone)")

    def ignored(saved):  # a resumed stage: the same settings, anywhere, and perhaps more episodes
        skip = WHERE_IT_RUNS | ({"representation"} if "representation_sha256" in saved else set())
        return skip | ({"episodes"} if config.episodes >= saved.get("episodes", 0) else set())

    guard_run(out, config, "policy", ignored, extra)
    saved = json.loads((out / "config.json").read_text())
    if saved["episodes"] != config.episodes:  # continued to more episodes: nothing so far depends on the total
        (out / "config.json").write_text(json.dumps({**saved, "episodes": config.episodes}, indent=1))
    state = out / "progress.json"
    done = json.loads(state.read_text()) if state.exists() else {"episodes": 0, "seconds": 0.0}
    # Each worker's finished training episodes: its next episode's seed follows from them (rl.env.EpisodeSeeds).
    # A run saved before this count existed resumes as if its workers had finished none.
    worker_episodes = done.get("worker_episodes", [0] * config.envs)
    if state.exists() and done["episodes"] >= config.episodes:  # finished (episodes 0: cloned, rl.demonstrations)
        if not (out / "policy.pt").exists():  # not committed (it bundles the representation): remade
            export_policy(config, out)
        return read_csv(out / "curve.csv") if (out / "curve.csv").exists() else []
    env_args = {  # absolute: environments may run in other processes, with another working directory
        "scenario": str(Path(_training_scenario(config, out)).resolve()),
        "checkpoint": None if config.representation is None else str(Path(config.representation).resolve()),
        "max_steps": config.max_steps,
        "observation": config.observation,
        "end_at_completion": config.end_at_completion,
        "gamma": config.gamma,
        "hole_error": config.hole_error,
    }
    seeds = (config.seed, worker_episodes)
    if config.envs > 1:
        env = make_vector_env(
            config.envs,
            True,
            config.vec_env,
            config.address,
            episode_seeds=seeds,
            action_map=config.action_map,
            **env_args,
        )
    else:  # the env runs here, on one core (as each worker does): torch's own threads would fight over it
        torch.set_num_threads(1)
        env = DummyVecEnv([lambda: training_env(True, seeds, action_map=config.action_map, **env_args)])
    evaluation_env = PegInsertionEnv(
        **{**env_args, "scenario": config.scenario, "end_at_completion": True}, render_mode=None
    )
    max_action = evaluation_env.scenario.control.max_action
    resumed = (out / "trpo.zip").exists() and done["episodes"] > 0
    start = out if resumed else (Path(config.init_from) if config.init_from else None)  # the model to load
    if start is not None and not (start / "trpo.zip").is_file():
        raise FileNotFoundError(f"policy config init_from: {start} has no trpo.zip")
    if start is not None:
        check_format(start)  # an old run folder's pickles are never read (rl.run_state)
    if config.normalize:
        if start is not None:
            env = load_normalizer(start, env)
        else:
            env = VecNormalize(env, norm_obs=True, norm_reward=True, gamma=config.gamma)
        if config.freeze_observation_statistics:
            freeze_observation_statistics(env)
    hyperparameters = {
        "n_steps": config.n_steps,
        "batch_size": min(config.batch_size, config.n_steps * config.envs),
        "learning_rate": config.learning_rate,
        "n_critic_updates": config.n_critic_updates,
        "gae_lambda": config.gae_lambda,
        "gamma": config.gamma,
        "target_kl": config.target_kl,
    }
    model = TRPO(
        "MlpPolicy",
        env,
        seed=config.seed,
        policy_kwargs={"net_arch": [config.hidden, config.hidden], "log_std_init": config.log_std_init},
        verbose=0,
        **hyperparameters,
    )
    if start is not None:  # its weights, optimiser state and counters, read without running code
        load_model(model, start)
    if config.demonstrations and start is None:
        normalizer = env if config.normalize else None
        if not _clone_demonstrations(config, model, normalizer, env_args, max_action, out, deadline):
            env.close()  # stopped between DAgger rounds: the rounds so far are saved, the rerun goes on
            return []
    curve, training_episodes = [], []  # training_episodes: rows for training_episodes.csv since the last save
    if resumed and (out / "curve.csv").exists():  # the rows so far (episodes read back as floats)
        curve = [{**row, "episodes": int(row["episodes"])} for row in read_csv(out / "curve.csv")]
    began, seconds_before = time.perf_counter(), done["seconds"]

    def network():
        return PolicyNetwork.from_sb3(model.policy, max_action, env if config.normalize else None, config.action_map)

    def save(episodes):
        save_model(model, out)
        if config.normalize:
            save_normalizer(env, out)
        save_policy(out / "policy.pt", config.representation, network(), config.observation)
        if curve:
            write_csv(out / "curve.csv", curve)
        if training_episodes:
            append_csv(out / "training_episodes.csv", training_episodes)
            training_episodes.clear()
        seconds = seconds_before + time.perf_counter() - began
        state.write_text(json.dumps({"episodes": episodes, "seconds": seconds, "worker_episodes": worker_episodes}))

    if config.demonstrations and not resumed:  # the cloned policy before any TRPO update: curve row 0
        curve.append({"episodes": 0, **evaluate_network(network(), evaluation_env, config.eval_trials, 10**6, False)})
        save(0)
        if config.episodes == 0:  # the clone only: no TRPO update
            env.close()
            _write_curve(out, curve)
            return curve

    bar = tqdm(total=config.episodes, initial=done["episodes"], unit="episode", disable=not progress)

    class Evaluate(BaseCallback):
        def __init__(self):
            super().__init__()
            self.episodes = done["episodes"]
            self.next_evaluation = (self.episodes // config.eval_every + 1) * config.eval_every

        def _on_step(self) -> bool:
            for worker in np.flatnonzero(self.locals["dones"]):
                info = self.locals["infos"][worker]
                training_episodes.append(
                    {
                        "worker": int(worker),
                        "episode": worker_episodes[worker],
                        "episode_seed": info.get("episode_seed"),
                        "outcome": info.get("outcome"),
                        "steps": info.get("steps"),
                        "normalized_reward": round(info.get("normalized_reward", float("nan")), 5),
                    }
                )
                worker_episodes[worker] += 1
            finished = int(sum(self.locals["dones"]))
            self.episodes += finished
            bar.update(finished)
            if self.episodes >= self.next_evaluation or self.episodes >= config.episodes:
                self.next_evaluation += config.eval_every
                seed = 10**6 + self.episodes * config.eval_trials
                row = {
                    "episodes": self.episodes,
                    **evaluate_network(network(), evaluation_env, config.eval_trials, seed, False),
                }
                curve.append(row)
                save(self.episodes)
                bar.set_postfix(reward=f"{row['normalized_reward_mean']:.3f}", completed=f"{row['completed']:.0%}")
                if deadline is not None and time.perf_counter() > deadline:
                    return False
            return self.episodes < config.episodes

    model.learn(total_timesteps=10**9, callback=Evaluate(), reset_num_timesteps=not resumed)
    bar.close()
    env.close()
    _write_curve(out, curve)
    return curve


def _clone_demonstrations(
    config: TrpoConfig, model, normalizer, env_args: dict, max_action: float, out: Path, deadline: float | None
) -> bool:
    """Clones ``model`` from ``config.demonstrations`` heuristic episodes and ``config.dagger`` DAgger rounds
    of as many (rl.demonstrations), collected once into out/demonstrations.npz (a resumed run reads them
    back and refits round by round, the same weights, then collects the rounds left); out/clone.pt is the
    policy cloned, before TRPO; out/demonstrations.json says what each round's driver did (outcomes,
    steps, peak forces: round 0 the heuristic's, then each clone's) and how well the last clone fits them
    all. Past ``deadline`` (perf_counter) it stops after a round, saved: returns whether it finished."""
    from vt_drake.rl.demonstrations import clone, collect_demonstrations

    path, rounds, demonstrations = out / "demonstrations.npz", [], {}

    def fit(demonstrations):
        return clone(model, demonstrations, normalizer, config.clone_epochs, seed=config.seed)

    def save(losses):
        np.savez_compressed(path, **demonstrations)
        summary = {"episodes": len(demonstrations["steps"]), "env_steps": int(demonstrations["steps"].sum())}
        (out / "demonstrations.json").write_text(json.dumps({**summary, **losses, "rounds": rounds}, indent=1))

    if path.exists():  # collected before: the clone is fit again round by round, as it was (the same weights)
        with np.load(path, allow_pickle=False) as saved:  # arrays only: an object array is refused
            demonstrations = dict(saved)
        rounds = json.loads((out / "demonstrations.json").read_text())["rounds"]
        for so_far in _round_prefixes(demonstrations, rounds):
            losses = fit(so_far)
    collected = len(rounds)
    for index in range(collected, config.dagger + 1):
        if len(rounds) > collected and deadline is not None and time.perf_counter() > deadline:
            save(losses)  # a stage ends between rounds, after one at least
            return False
        student = None
        if index:
            student = PolicyNetwork.from_sb3(model.policy, max_action, normalizer, config.action_map)
        new = collect_demonstrations(
            env_args,
            config.demonstrations,
            config.seed,
            config.action_map,
            config.expert_error,
            student,
            first=index * config.demonstrations,
            stochastic=config.dagger_stochastic,
            workers=config.demonstration_workers,
            expert_belief=config.expert_belief,
        )
        rounds.append(_round_summary(index, new))
        demonstrations = {k: np.concatenate([demonstrations.get(k, v[:0]), v]) for k, v in new.items()}
        losses = fit(demonstrations)
    if len(rounds) > collected:
        save(losses)
    network = PolicyNetwork.from_sb3(model.policy, max_action, normalizer, config.action_map)
    save_policy(out / "clone.pt", config.representation, network, config.observation)  # before any TRPO update
    return True


EPISODE_KEYS = ("outcome", "steps", "peak_contact_force")  # collect_demonstrations' per-episode arrays


def _round_prefixes(demonstrations: dict, rounds: list[dict]):
    """The demonstrations as they stood after each round (``rounds``: ``_round_summary``'s), first to last."""
    steps = episodes = 0
    for summary in rounds:
        steps, episodes = steps + summary["env_steps"], episodes + summary["episodes"]
        yield {k: v[:episodes] if k in EPISODE_KEYS else v[:steps] for k, v in demonstrations.items()}


def _round_summary(index: int, demonstrations: dict) -> dict:
    outcomes, counts = np.unique(demonstrations["outcome"], return_counts=True)
    peaks = demonstrations["peak_contact_force"]
    return {
        "round": index,
        "driver": "heuristic" if index == 0 else "clone",
        "episodes": len(peaks),
        "env_steps": int(demonstrations["steps"].sum()),
        "outcomes": {str(o): int(c) for o, c in zip(outcomes, counts, strict=True)},
        "peak_contact_force_median": float(np.median(peaks)),
        "peak_contact_force_max": float(np.max(peaks)),
    }


def plot_reward_curve(axis, curve: list[dict], label=None) -> None:
    """Evaluation reward of a training curve (rows of curve.csv): the mean, and a ±std band, vs episodes."""
    x = np.array([row["episodes"] for row in curve])
    mean = np.array([row["normalized_reward_mean"] for row in curve])
    std = np.array([row["normalized_reward_std"] for row in curve])
    (line,) = axis.plot(x, mean, label=label)
    axis.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.25)
    axis.set_ylabel("normalised episode reward")


def _write_curve(out: Path, curve: list[dict]) -> None:
    if not curve:
        return
    write_csv(out / "curve.csv", curve)
    plt = pyplot()

    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.5))
    plot_reward_curve(left, curve)
    right.plot([row["episodes"] for row in curve], [row["completed"] for row in curve])
    right.set_ylabel("completed insertions")
    for a in (left, right):
        a.set_xlabel("training episodes")
        a.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(out / "curve.png", dpi=90)
    plt.close(figure)
