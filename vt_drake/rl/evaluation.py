"""Evaluation of a policy over seeded episodes: normalised reward (mean, std) and outcome shares.

``evaluate_checkpoint`` runs a saved policy (``policy.pt``: representation +
actor) as the ``TorchPolicy`` system in the closed-loop diagram, the way it is
deployed; ``run_episodes`` runs an sb3 model on a ``PegInsertionEnv`` (what
training's periodic evaluation uses). The normalised episode reward is
Σ reward / (steps · the completion reward), as ``EpisodeResult`` defines it.
"""

import numpy as np

from vt_drake.systems.task_reward import Stage


def summarise(rewards, stages) -> dict:
    """Normalised episode rewards and final stage names -> mean, std and the share of each outcome."""
    shares = {s.name.lower(): stages.count(s.name.lower()) / len(stages) for s in Stage}
    return {
        "normalized_reward_mean": float(np.mean(rewards)),
        "normalized_reward_std": float(np.std(rewards)),
        **shares,
    }


def run_episodes(model, env, episodes: int, seed: int, deterministic: bool) -> dict:
    """``summarise`` over seeded episodes of an sb3 model on an env (wrapped or not)."""
    rewards, stages = [], []
    best = env.unwrapped.scenario.reward.completion
    for i in range(episodes):
        observation, info = env.reset(seed=seed + i)
        total, steps, done = 0.0, 0, False
        while not done:
            action, _ = model.predict(observation, deterministic=deterministic)
            observation, reward, terminated, truncated, info = env.step(action)
            total, steps, done = total + reward, steps + 1, terminated or truncated
        rewards.append(total / (best * steps))
        stages.append(info["stage"])
    return summarise(rewards, stages)


def evaluate_checkpoint(checkpoint, scenario, episodes: int, seed: int, max_steps: int, stochastic: bool) -> dict:
    """``summarise`` over episodes seed, seed+1, ... of a ``policy.pt`` in the closed loop."""
    from vt_drake.closed_loop import build_closed_loop, run_episode
    from vt_drake.policies.torch_policy import make_torch_policy

    loop = build_closed_loop(scenario, make_torch_policy(checkpoint, scenario, stochastic))
    results = [run_episode(loop, seed + i, max_steps * scenario.control.policy_period) for i in range(episodes)]
    return summarise([r.normalized_reward for r in results], [r.stage.name.lower() for r in results])
