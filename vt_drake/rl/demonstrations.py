"""Demonstrations: the scripted heuristic's episodes, and a TRPO policy cloned from them before training.

A departure from the paper, which trains TRPO from scratch (still the default: ``TrpoConfig.demonstrations``
0). Under the protective stop, TRPO from scratch learned to land gently or to slam, never to insert
(docs/policy.md, "Under the protective stop"); the heuristic inserts at 35-57 N. So, as DAPG
(Rajeswaran et al., RSS 2018) does for dexterous manipulation, the policy first imitates the expert
(behaviour cloning, on the learned policy's own observation, in its normalised action space) and its
critic learns the demonstrations' returns; TRPO then improves it on the task's reward. The expert is the
privileged heuristic (``PegInsertionEnv(expert="heuristic")``, the plant's hole pose, optionally with a
per-episode belief error, so that its demonstrations include the compliant search): the student sees only
its observation (a teacher-student split; with z alone it cannot know what the teacher knew, and it
learns what can be inferred from z). A clone drifts where the expert never went (it lands beside the
hole: the expert's descents are all centred), so DAgger (Ross et al., AISTATS 2011) follows: the clone
drives, the heuristic labels what it would do in each state reached, and the clone is refit on all
labels so far. Demonstration steps are simulated env steps and count in a run's
budget (``progress.json``).
"""

import numpy as np
import torch

from vt_drake.policies.torch_policy import ACTION_MAPS
from vt_drake.rl.env import PegInsertionEnv, episode_seed

DEMONSTRATION_WORKER = 10**6  # the pseudo worker number of demonstration episodes' seeds (no training worker's)


def normalised_action(delta, max_action: float, action_map: str) -> np.ndarray:
    """The normalised action a in [-1, 1]^3 whose Δx = max_action · map(a) is ``delta`` (m), clipped to the
    bound: the inverse of ``normalised_actions`` (the maps are increasing; bisection)."""
    target = np.clip(np.asarray(delta, dtype=float) / max_action, -1.0, 1.0)
    mapped = ACTION_MAPS[action_map]
    low, high = -np.ones_like(target), np.ones_like(target)
    for _ in range(50):  # 2^-50 of the interval
        middle = (low + high) / 2
        below = mapped(middle) < target
        low, high = np.where(below, middle, low), np.where(below, high, middle)
    return ((low + high) / 2).astype(np.float32)


def collect_demonstrations(
    env_args: dict,
    episodes: int,
    seed: int,
    action_map: str,
    expert_error: float = 0.0,
    student=None,
    first: int = 0,
    stochastic: bool = False,
    workers: int = 1,
    expert_belief: str | None = None,
):
    """``episodes`` episodes in ``PegInsertionEnv(**env_args)`` labelled by the heuristic: driven by it, or by
    ``student`` (a ``PolicyNetwork``: DAgger's step; its mean action, or with ``stochastic`` a sample of
    its Gaussian, the noise drawn from the episode's seed: the states TRPO's exploration visits); the
    heuristic's belief of the hole the plant's with ``expert_error``, or ``expert_belief``'s (``rl.env``). A dict
    of arrays, one row per step (``observation``, the expert's normalised ``action``, ``reward``,
    ``episode``, ``done``) and one per episode (``outcome``, ``steps``, ``peak_contact_force``). Episode i
    resets with ``episode_seed(seed, DEMONSTRATION_WORKER, first + i)``: none is a training or held-out
    episode. Each episode depends on its seed alone, so ``workers`` > 1 runs consecutive blocks of them as
    Ray tasks (``vt_drake.cluster``) and returns the same arrays, in episode order."""
    if workers > 1 and episodes > 1:
        from vt_drake.cluster import connect, run

        connect()
        bounds = np.linspace(first, first + episodes, min(workers, episodes) + 1).astype(int)
        blocks = [(lo, hi - lo) for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
        items = [
            (env_args, n, seed, action_map, expert_error, student, lo, stochastic, 1, expert_belief) for lo, n in blocks
        ]
        done = sorted((item[6], result) for item, result in run(_block, items, len(items)))
        return {key: np.concatenate([result[key] for _, result in done]) for key in done[0][1]}
    expert = "drives" if student is None else "labels"
    env = PegInsertionEnv(**env_args, expert=expert, expert_error=expert_error, expert_belief=expert_belief)
    max_action = env.scenario.control.max_action
    rows = {"observation": [], "action": [], "reward": [], "episode": [], "done": []}
    outcomes, steps, peaks = [], [], []
    for i in range(first, first + episodes):
        observation, _ = env.reset(seed=episode_seed(seed, DEMONSTRATION_WORKER, i))
        noise = np.random.default_rng(episode_seed(seed, DEMONSTRATION_WORKER, i)) if stochastic else None
        done = False
        while not done:
            with torch.no_grad():
                if student is None:
                    action = np.zeros(3)
                else:
                    action = student.act(observation, None if noise is None else noise.standard_normal(3))
            following, reward, terminated, truncated, info = env.step(action.astype(np.float32))
            done = terminated or truncated
            label = normalised_action(info["expert_action"], max_action, action_map)
            for key, value in zip(rows, (observation, label, reward, i, done), strict=True):
                rows[key].append(value)
            observation = following
        outcomes.append(info["outcome"])
        steps.append(info["steps"])
        peaks.append(float(env.station_output("task.peak_contact_force")[0]))
    arrays = {key: np.asarray(value) for key, value in rows.items()}
    arrays["observation"] = arrays["observation"].astype(np.float32)
    episodes = {"outcome": outcomes, "steps": steps, "peak_contact_force": peaks}
    return arrays | {key: np.asarray(value) for key, value in episodes.items()}


def _block(item) -> dict:
    """A Ray task: ``collect_demonstrations`` of one block of episodes, in one worker."""
    torch.set_num_threads(1)
    return collect_demonstrations(*item)


def discounted(rewards: np.ndarray, done: np.ndarray, gamma: float, backward: bool) -> np.ndarray:
    """Per step, the discounted sum of an episode's rewards: from the step to the episode's end (``backward``,
    the return a critic learns), or from the episode's start to the step (what ``VecNormalize`` tracks)."""
    order = range(len(rewards) - 1, -1, -1) if backward else range(len(rewards))
    out, running = np.zeros(len(rewards)), 0.0
    for k in order:
        if backward and done[k]:
            running = 0.0
        running = rewards[k] + gamma * running
        out[k] = running
        if not backward and done[k]:
            running = 0.0
    return out


def clone(model, demonstrations: dict, normalizer=None, epochs: int = 200, batch: int = 256, seed: int = 0) -> dict:
    """Behaviour cloning of ``model``'s policy (an sb3 ``TRPO``) on ``demonstrations``: the actor's mean is fit
    to the normalised actions (squared error; its log std stays as initialised) and the critic to the
    discounted returns-to-go, both on the observations as the policy sees them. With a ``VecNormalize``
    ``normalizer`` its observation and return statistics start from the demonstrations' (so the
    policy's inputs and rewards are scaled as they will be in training). Returns the final losses."""
    observations, rewards, done = demonstrations["observation"], demonstrations["reward"], demonstrations["done"]
    gamma = model.gamma
    returns = discounted(rewards, done, gamma, backward=True)
    if normalizer is not None:
        statistics = normalizer.obs_rms
        statistics.mean, statistics.var, statistics.count = observations.mean(0), observations.var(0), len(observations)
        forward = discounted(rewards, done, gamma, backward=False)
        normalizer.ret_rms.mean, normalizer.ret_rms.var = forward.mean(), forward.var()
        normalizer.ret_rms.count = len(forward)
        observations = normalizer.normalize_obs(observations)
        returns = returns / np.sqrt(normalizer.ret_rms.var + normalizer.epsilon)
    policy = model.policy
    x = torch.as_tensor(observations, dtype=torch.float32)
    actions = torch.as_tensor(demonstrations["action"], dtype=torch.float32)
    targets = torch.as_tensor(returns, dtype=torch.float32)
    parameters = [p for name, p in policy.named_parameters() if name != "log_std"]
    optimizer = torch.optim.Adam(parameters, lr=1e-3)
    generator = torch.Generator().manual_seed(seed)
    for _ in range(epochs):
        for index in torch.randperm(len(x), generator=generator).split(batch):
            latent_pi, latent_vf = policy.mlp_extractor(policy.extract_features(x[index]))
            actor = ((policy.action_net(latent_pi) - actions[index]) ** 2).mean()
            critic = ((policy.value_net(latent_vf).squeeze(-1) - targets[index]) ** 2).mean()
            optimizer.zero_grad()
            (actor + critic).backward()
            optimizer.step()
    with torch.no_grad():
        latent_pi, latent_vf = policy.mlp_extractor(policy.extract_features(x))
        actor = float(((policy.action_net(latent_pi) - actions) ** 2).mean())
        critic = float(((policy.value_net(latent_vf).squeeze(-1) - targets) ** 2).mean())
    return {"actor_mse": actor, "critic_mse": critic, "return_variance": float(targets.var())}
