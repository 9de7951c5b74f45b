"""TRPO on the frozen representation (spec.md section 5), with sb3-contrib's maintained TRPO.

The policy is sb3's MlpPolicy (2 hidden layers) on the 128-d features of
``PegInsertionEnv(checkpoint=...)``, Gaussian and stochastic while training.
Every ``eval_every`` training episodes, ``eval_trials`` stochastic episodes
are run on a separate env: normalised reward (mean, std) and the share of
each outcome go to ``curve.csv`` (and ``curve.png`` at the end); the model
is saved as ``trpo.zip`` then. The paper's protocol is the ``paper`` preset.
"""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from vt_drake.reporting import pyplot, write_csv
from vt_drake.rl.env import PegInsertionEnv
from vt_drake.systems.task_reward import Stage


@dataclasses.dataclass
class TrpoConfig:
    scenario: str = "square"
    representation: str = "logs/representation/full-quick/last.pt"
    out: str = "logs/policy"
    episodes: int = 1200  # training episodes
    max_steps: int = 500  # policy steps per episode
    eval_every: int = 10  # training episodes between evaluations
    eval_trials: int = 10
    n_steps: int = 2048  # environment steps per TRPO update
    hidden: int = 64
    seed: int = 0


TRPO_PRESETS = {
    "paper": TrpoConfig(),
    # Fits a session on this 2-core machine: 40 episodes of 100 steps.
    "small": TrpoConfig(episodes=40, max_steps=100, eval_every=10, eval_trials=3, n_steps=512),
}


def run_episodes(model, env, episodes: int, seed: int, deterministic: bool) -> dict:
    """Normalised reward (mean, std) and outcome shares over seeded episodes."""
    rewards, stages = [], []
    best = env.scenario.reward.completion
    for i in range(episodes):
        observation, info = env.reset(seed=seed + i)
        total, steps, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(observation, deterministic=deterministic)
            observation, reward, terminated, truncated, info = env.step(action)
            total, steps, done = total + reward, steps + 1, terminated or truncated
        rewards.append(total / (best * steps))
        stages.append(info["stage"])
    shares = {s.name.lower(): stages.count(s.name.lower()) / episodes for s in Stage}
    return {
        "normalized_reward_mean": float(np.mean(rewards)),
        "normalized_reward_std": float(np.std(rewards)),
        **shares,
    }


def train_policy(config: TrpoConfig, progress: bool = True) -> list[dict]:
    from sb3_contrib import TRPO
    from stable_baselines3.common.callbacks import BaseCallback

    out = Path(config.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(dataclasses.asdict(config), indent=1))
    env = PegInsertionEnv(config.scenario, checkpoint=config.representation, max_steps=config.max_steps)
    evaluation_env = PegInsertionEnv(config.scenario, checkpoint=config.representation, max_steps=config.max_steps)
    env.reset(seed=config.seed)
    model = TRPO(
        "MlpPolicy",
        env,
        n_steps=config.n_steps,
        batch_size=min(128, config.n_steps),
        seed=config.seed,
        policy_kwargs={"net_arch": [config.hidden, config.hidden]},
        verbose=0,
    )
    curve = []

    class Evaluate(BaseCallback):
        def __init__(self):
            super().__init__()
            self.episodes = 0

        def _on_step(self) -> bool:
            self.episodes += int(sum(self.locals["dones"]))
            if self.locals["dones"].any() and self.episodes % config.eval_every == 0:
                seed = 10**6 + self.episodes * config.eval_trials
                row = {
                    "episodes": self.episodes,
                    **run_episodes(self.model, evaluation_env, config.eval_trials, seed, False),
                }
                curve.append(row)
                self.model.save(out / "trpo.zip")
                if progress:
                    sys.stderr.write(
                        f"\r  episodes {self.episodes}/{config.episodes}  eval reward "
                        f"{row['normalized_reward_mean']:.3f} ± {row['normalized_reward_std']:.3f}  "
                        f"completed {row['completed']:.0%}   "
                    )
            return self.episodes < config.episodes

    model.learn(total_timesteps=config.episodes * config.max_steps, callback=Evaluate())
    model.save(out / "trpo.zip")
    if progress:
        sys.stderr.write("\n")
    _write_curve(out, curve)
    return curve


def _write_curve(out: Path, curve: list[dict]) -> None:
    if not curve:
        return
    write_csv(out / "curve.csv", curve)
    plt = pyplot()

    x = [row["episodes"] for row in curve]
    mean = np.array([row["normalized_reward_mean"] for row in curve])
    std = np.array([row["normalized_reward_std"] for row in curve])
    figure, (left, right) = plt.subplots(1, 2, figsize=(10, 3.5))
    left.plot(x, mean)
    left.fill_between(x, mean - std, mean + std, alpha=0.3)
    left.set_ylabel("normalised episode reward")
    right.plot(x, [row["completed"] for row in curve])
    right.set_ylabel("completed insertions")
    for a in (left, right):
        a.set_xlabel("training episodes")
        a.grid(alpha=0.3)
    figure.tight_layout()
    figure.savefig(out / "curve.png", dpi=90)
    plt.close(figure)
