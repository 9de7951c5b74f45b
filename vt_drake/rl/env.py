"""PegInsertionEnv: a Gymnasium environment over the station diagram.

One ``step`` is one policy period (50 ms): the action Δx (m, W) is held by a
constant source in the diagram, the simulation advances, and the reward is
``task.reward`` after the step. ``terminated`` when the insertion completes,
``truncated`` at ``max_steps``; ``info["stage"]`` is the furthest stage.
Observations are the raw modalities (a Dict: image uint8 128×128×3, F/T
window 32×6 N/N·m, proprio 13) or, given a representation checkpoint, the
frozen encoder's 128-d features. Seeding follows Gymnasium: ``reset(seed=s)``
draws the episode's Drake seed from the env's generator.
"""

import collections
import time

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from pydrake.systems.analysis import Simulator

from vt_drake.closed_loop import build_closed_loop
from vt_drake.learning.train import load_checkpoint
from vt_drake.policies import make_constant_policy
from vt_drake.scenario import Scenario, load_scenario
from vt_drake.systems.task_reward import Stage


class PegInsertionEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, scenario: Scenario | str = "square", checkpoint=None, max_steps: int = 500, render_mode=None):
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.max_steps, self.render_mode = max_steps, render_mode
        bound = self.scenario.control.max_action
        self.action_space = spaces.Box(-bound, bound, shape=(3,), dtype=np.float32)
        self.encoder = None
        if checkpoint is not None:
            self.encoder, _ = load_checkpoint(checkpoint)
            self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self.encoder.config.z_dim,), dtype=np.float32)
        else:
            self.observation_space = spaces.Dict(
                {
                    "image": spaces.Box(0, 255, shape=(128, 128, 3), dtype=np.uint8),
                    "ft": spaces.Box(-np.inf, np.inf, shape=(self.scenario.ft.window, 6), dtype=np.float32),
                    "proprio": spaces.Box(-np.inf, np.inf, shape=(13,), dtype=np.float32),
                }
            )
        policy = make_constant_policy(np.zeros(3))
        self._loop = build_closed_loop(self.scenario, policy)
        self._source = policy.GetSubsystemByName("constant_action")
        self._simulator = Simulator(self._loop.diagram)
        self._context = self._simulator.get_mutable_context()
        self._source_context = self._source.GetMyMutableContextFromRoot(self._context)
        self._steps = 0
        self.timings = collections.Counter()  # seconds spent in physics, render, encoder (for benchmarks)

    def _port(self, name):
        return self._loop.diagram.GetOutputPort(name).Eval(self._context)

    def _observation(self):
        start = time.perf_counter()
        image = np.array(self._port("camera.rgb").data)
        self.timings["render"] += time.perf_counter() - start
        ft = self._port("ft.window").reshape(-1, 6).astype(np.float32)
        proprio = np.concatenate([self._port("robot.ee_pose"), self._port("robot.ee_velocity")]).astype(np.float32)
        if self.encoder is None:
            return {"image": image, "ft": ft, "proprio": proprio}
        start = time.perf_counter()
        features = self.encoder.encode_observation(image, ft, proprio[:7], proprio[7:])
        self.timings["encoder"] += time.perf_counter() - start
        return features

    def _stage(self) -> Stage:
        return Stage(int(self._port("task.stage")[0]))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(2**31 - 1))
        self._loop.reset(self._context, episode_seed)
        self._source.get_mutable_source_value(self._source_context).set_value(np.zeros(3))
        self._simulator.Initialize()
        self._steps = 0
        return self._observation(), {"stage": self._stage().name.lower(), "episode_seed": episode_seed}

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=float), self.action_space.low, self.action_space.high)
        self._source.get_mutable_source_value(self._source_context).set_value(action)
        self._steps += 1
        start = time.perf_counter()
        self._simulator.AdvanceTo(self._steps * self.scenario.control.policy_period)
        self.timings["physics and control"] += time.perf_counter() - start
        reward = float(self._port("task.reward")[0])
        stage = self._stage()
        terminated = stage == Stage.COMPLETED
        truncated = not terminated and self._steps >= self.max_steps
        return self._observation(), reward, terminated, truncated, {"stage": stage.name.lower()}

    def render(self):
        if self.render_mode == "rgb_array":
            return np.array(self._port("camera.rgb").data)
        return None


def normalised_actions(env: PegInsertionEnv) -> gym.Env:
    """The env with actions in [-1, 1]^3 (times ``control.max_action`` = Δx in m), the scale sb3's Gaussian
    policies assume: their initial std is 1, which in metres would be a hundred times the action bound."""
    one = np.ones(3, dtype=np.float32)
    return gym.wrappers.RescaleAction(env, -one, one)


def _single_threaded_env(normalised: bool, **kwargs):
    torch.set_num_threads(1)  # one core per worker: torch's own threads would fight over them
    env = PegInsertionEnv(**kwargs)
    return normalised_actions(env) if normalised else env


def make_vector_env(count: int, normalised: bool = False, **kwargs):
    """``count`` environments in spawned worker processes (sb3's SubprocVecEnv), one core each;
    ``normalised``: each wrapped by ``normalised_actions``."""
    import functools

    from stable_baselines3.common.vec_env import SubprocVecEnv

    worker = functools.partial(_single_threaded_env, normalised, **kwargs)
    return SubprocVecEnv([worker] * count, start_method="spawn")
