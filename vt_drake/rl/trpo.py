"""TRPO on the frozen representation (spec.md section 5), with sb3-contrib's maintained TRPO.

The policy is sb3's MlpPolicy (2 hidden layers) on the 128-d features of
``PegInsertionEnv(checkpoint=...)``, Gaussian and stochastic while training,
in the normalised action space of ``normalised_actions``. Training runs on
``envs`` environments (worker processes when more than one). After every
``eval_every`` training episodes, ``eval_trials`` stochastic episodes are run
on a separate env: normalised reward (mean, std) and the share of each outcome
go to ``curve.csv`` (and ``curve.png`` at the end), and the policy is saved,
both as sb3's ``trpo.zip`` and as ``policy.pt`` (representation + actor, what
``TorchPolicy`` and ``vt-evaluate`` load). The paper's protocol is the
``paper`` preset.
"""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from vt_drake.policies.torch_policy import PolicyNetwork, save_policy
from vt_drake.reporting import pyplot, write_csv
from vt_drake.rl.env import PegInsertionEnv, make_vector_env, normalised_actions
from vt_drake.rl.evaluation import run_episodes


@dataclasses.dataclass
class TrpoConfig:
    scenario: str = "square"
    representation: str = "logs/representation/full-quick/last.pt"
    out: str = "logs/policy"
    episodes: int = 1200  # training episodes
    max_steps: int = 500  # policy steps per episode
    eval_every: int = 10  # training episodes between evaluations
    eval_trials: int = 10
    n_steps: int = 2048  # environment steps per TRPO update (per env)
    hidden: int = 64
    envs: int = 1  # training environments; more than one run in worker processes, a core each
    seed: int = 0


TRPO_PRESETS = {
    "paper": TrpoConfig(),
    # Fits a session on this 2-core machine: 40 episodes of 100 steps.
    "small": TrpoConfig(episodes=40, max_steps=100, eval_every=10, eval_trials=3, n_steps=512),
}


def train_policy(config: TrpoConfig, progress: bool = True) -> list[dict]:
    from sb3_contrib import TRPO
    from stable_baselines3.common.callbacks import BaseCallback

    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(dataclasses.asdict(config), indent=1))
    env_args = {"scenario": config.scenario, "checkpoint": config.representation, "max_steps": config.max_steps}
    if config.envs > 1:
        env = make_vector_env(config.envs, normalised=True, **env_args)
        env.seed(config.seed)
    else:
        env = normalised_actions(PegInsertionEnv(**env_args))
        env.reset(seed=config.seed)
    evaluation_env = normalised_actions(PegInsertionEnv(**env_args))
    max_action = evaluation_env.unwrapped.scenario.control.max_action
    model = TRPO(
        "MlpPolicy",
        env,
        n_steps=config.n_steps,
        batch_size=min(128, config.n_steps * config.envs),
        seed=config.seed,
        policy_kwargs={"net_arch": [config.hidden, config.hidden]},
        verbose=0,
    )
    curve = []

    def save():
        model.save(out / "trpo.zip")
        save_policy(out / "policy.pt", config.representation, PolicyNetwork.from_sb3(model.policy, max_action))

    class Evaluate(BaseCallback):
        def __init__(self):
            super().__init__()
            self.episodes, self.next_evaluation = 0, config.eval_every

        def _on_step(self) -> bool:
            self.episodes += int(sum(self.locals["dones"]))
            if self.episodes >= self.next_evaluation:
                self.next_evaluation += config.eval_every
                seed = 10**6 + self.episodes * config.eval_trials
                row = {
                    "episodes": self.episodes,
                    **run_episodes(self.model, evaluation_env, config.eval_trials, seed, False),
                }
                curve.append(row)
                save()
                if progress:
                    sys.stderr.write(
                        f"\r  episodes {self.episodes}/{config.episodes}  eval reward "
                        f"{row['normalized_reward_mean']:.3f} ± {row['normalized_reward_std']:.3f}  "
                        f"completed {row['completed']:.0%}   "
                    )
            return self.episodes < config.episodes

    model.learn(total_timesteps=config.episodes * config.max_steps, callback=Evaluate())
    save()
    env.close()
    if progress:
        sys.stderr.write("\n")
    _write_curve(out, curve)
    return curve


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
