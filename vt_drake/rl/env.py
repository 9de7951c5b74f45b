"""PegInsertionEnv: a Gymnasium environment over the station diagram.

One ``step`` is one policy period (50 ms): the action Δx (m, W) is held by a
constant source in the diagram, the simulation advances, and the reward is
``task.reward`` after the step (the staged reward of ``scenario.reward``).

Episode semantics (docs/policy.md): by default the paper's. An episode runs
``max_steps`` steps whatever happens (``truncated`` then, never
``terminated``), and a completed peg that stays at the bottom keeps earning
the completion reward, so completing-and-staying is worth more than
inserting, which is worth more than hovering aligned. With
``end_at_completion`` the episode ends (``terminated``) at the completion
instead, and that last reward adds the discounted value of staying completed,
completion · γ/(1 − γ): the same ordering under the discounted return
training uses, and fewer simulated steps. Either way ``info`` at the end
carries the paper's normalised episode reward (``normalized_reward``, post-
completion steps counted at the completion reward) and ``info["stage"]`` is
the furthest stage. A protective stop (``scenario.safety``) ends the episode at
once (``terminated``; ``info["outcome"]`` is ``stopped``, ``info["stop"]`` says
which limit and when), and that step's reward adds ``reward.stop_reward``.

Observations: the raw modalities (a Dict: image uint8 128×128×3, F/T window
32×6 N/N·m, proprio 13) without a checkpoint, else one of
``policies.observation.OBSERVATIONS`` (the frozen representation's z, z beside
proprio, or the privileged ``state``, which needs no checkpoint and renders
nothing). Seeding follows Gymnasium: ``reset(seed=s)`` draws the episode's
Drake seed from the env's generator; ``reset(options={"episode_seed": n})`` starts
from Drake seed n itself: the box pose and start state of the heuristic's evaluation episode n
(``closed_loop.run_episode(loop, n)``), and with ``"deployed": True`` those of a learned policy's
evaluation episode n (whose noise source takes a number from the seed first: ``ClosedLoop.reset``).
A reset whose start state fails (an IK or solver error) is retried with the next seed (with a given
episode seed it is raised), and a step whose simulation fails ends the episode (truncated,
``info["error"]``), each with a logged warning, so that hours of training survive one bad episode.

An ``expert`` (the scripted heuristic) gives, in ``info["expert_action"]``, the Δx (m, W) it commands
for each step, decided from the observations at the step's start as a learned action is, beside the
same observation, reward and outcome a learned policy gets (``rl.demonstrations``): with
``"drives"`` it drives the loop (``step`` ignores its argument: demonstrations); with ``"labels"`` the
actions drive and the heuristic only reads the station (its target the generator's, ``follow_target``):
what the expert would do where the learner goes (DAgger). ``expert_error`` (m) is the std (x and y,
H) of a per-episode error of the expert's belief of the hole (``HeuristicPolicy.set_belief_error``),
drawn at reset: demonstrations of its compliant search. With ``expert_belief="head"`` the expert instead
believes the hole where the representation's hole head places it from the episode's first observation
(``head_belief_error``): every one of its actions is then a function of what a student on that head
observes (the head's estimate, the F/T, the arm's kinematics), and it searches by touch from there.
"""

import collections
import logging
import time

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces

from vt_drake.closed_loop import build_closed_loop
from vt_drake.learning.checkpoint import load_checkpoint
from vt_drake.policies import make_constant_policy
from vt_drake.policies.heuristic import HeuristicPolicy
from vt_drake.policies.observation import (
    encode,
    head_hole,
    hole_memory,
    observation_ports,
    observation_size,
    observe,
)
from vt_drake.policies.torch_policy import SEED_DRAWS
from vt_drake.scenario import Scenario, load_scenario
from vt_drake.systems.episode_statistics import stop_reason
from vt_drake.systems.task_reward import Stage, normalized_return

LOG = logging.getLogger(__name__)
RESET_ATTEMPTS = 10
EXPERT_MODES = (None, "drives", "labels")  # where the heuristic expert is (docstring)
EXPERT_BELIEFS = (None, "head")  # where the expert believes the hole: the plant's (+ expert_error), z's head's


class PegInsertionEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        scenario: Scenario | str = "square",
        checkpoint=None,
        max_steps: int = 500,
        render_mode=None,
        observation: str | None = None,
        end_at_completion: bool = False,
        gamma: float = 0.99,
        hole_error: float = 0.0,
        expert: str | None = None,
        expert_error: float = 0.0,
        locator_memory: int | None = None,
        expert_belief: str | None = None,
    ):
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.max_steps, self.render_mode = max_steps, render_mode
        self.end_at_completion, self.gamma = end_at_completion, gamma
        # m: std (x and y, H) of a per-episode error of the hole's position in the ``state`` observation,
        # drawn at reset from the env's seed: how well must a policy know where the hole is?
        if hole_error and observation != "state":
            raise ValueError("hole_error applies to the state observation only")
        self.hole_error, self._believed_offset = hole_error, np.zeros(3)
        if expert not in EXPERT_MODES:
            raise ValueError(f"expert {expert!r}: expected one of {EXPERT_MODES}")
        if expert_error and expert is None:
            raise ValueError("expert_error needs an expert")
        if expert_belief not in EXPERT_BELIEFS:
            raise ValueError(f"expert_belief {expert_belief!r}: expected one of {EXPERT_BELIEFS}")
        if expert_belief and (expert is None or expert_error):
            raise ValueError("expert_belief needs an expert, and takes the place of expert_error")
        self.expert_error, self.expert_belief = expert_error, expert_belief
        bound = self.scenario.control.max_action
        self.action_space = spaces.Box(-bound, bound, shape=(3,), dtype=np.float32)
        self.encoder = None  # locator_memory: load_checkpoint's (the median of the episode's last K hole estimates)
        if checkpoint is not None:
            self.encoder = load_checkpoint(checkpoint, locator_memory=locator_memory)[0]
        if expert_belief == "head" and (self.encoder is None or not self.encoder.config.hole_head):
            raise ValueError("expert_belief 'head' needs a representation with a hole head (ModelConfig.hole_head)")
        self.observation_kind = observation or ("representation" if checkpoint is not None else "raw")
        if self.observation_kind == "raw":
            self._ports = ("camera.rgb", "ft.window", "robot.ee_pose", "robot.ee_velocity")
            self.observation_space = spaces.Dict(
                {
                    "image": spaces.Box(0, 255, shape=(128, 128, 3), dtype=np.uint8),
                    "ft": spaces.Box(-np.inf, np.inf, shape=(self.scenario.ft.window, 6), dtype=np.float32),
                    "proprio": spaces.Box(-np.inf, np.inf, shape=(13,), dtype=np.float32),
                }
            )
        else:
            self._ports = observation_ports(self.observation_kind, self.encoder)
            size = observation_size(self.observation_kind, self.encoder)
            self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        drives = expert == "drives"
        policy = HeuristicPolicy(self.scenario) if drives else make_constant_policy(np.zeros(3))
        shadow = HeuristicPolicy(self.scenario, follow_target=True) if expert == "labels" else None
        self._loop = build_closed_loop(self.scenario, policy, shadow=shadow)
        self._expert = {"drives": (policy, "policy.action"), "labels": (shadow, "shadow.action")}.get(expert)
        self._simulator = self._loop.simulator
        self._context = self._simulator.get_mutable_context()
        self._source = None if drives else policy.GetSubsystemByName("constant_action")
        self._source_context = None if drives else self._source.GetMyMutableContextFromRoot(self._context)
        self._steps, self._reward_sum, self._memory, self._episode_seed = 0, 0.0, None, None
        self.timings = collections.Counter()  # seconds spent in physics, render, encoder (for benchmarks)

    def _port(self, name):
        return self._loop.diagram.GetOutputPort(name).Eval(self._context)

    def station_output(self, name: str):
        """A station output's value now (``task.peak_contact_force``, ...): what evaluations report."""
        return self._port(name)

    def _observation(self):
        values = {}
        for name in self._ports:
            start = time.perf_counter()
            value = self._port(name)
            values[name] = np.array(value.data) if name == "camera.rgb" else value
            if name == "camera.rgb":
                self.timings["render"] += time.perf_counter() - start
        if self.observation_kind == "raw":
            proprio = np.concatenate([values["robot.ee_pose"], values["robot.ee_velocity"]]).astype(np.float32)
            ft = values["ft.window"].reshape(-1, 6).astype(np.float32)
            return {"image": values["camera.rgb"], "ft": ft, "proprio": proprio}
        start = time.perf_counter()
        if self.hole_error:  # the believed hole centre is off by the episode's error: p_HE as believed
            values["task.peg_in_hole"] = values["task.peg_in_hole"] - np.concatenate([self._believed_offset, [0] * 4])
        features = observe(self.observation_kind, values, self.encoder, self._memory)
        self.timings["encoder"] += time.perf_counter() - start
        return features

    def head_belief_error(self) -> np.ndarray:
        """Where the representation's hole head places the hole from the observation now, less where the
        plant has it: m, in H's x and y (``HeuristicPolicy.set_belief_error``'s offset)."""
        values = {name: self._port(name) for name in ("ft.window", "robot.ee_pose", "robot.ee_velocity")}
        values["camera.rgb"] = np.array(self._port("camera.rgb").data)
        p_WH_head = head_hole(self.encoder, encode(values, self.encoder))
        station = self._loop.station
        X_WH = station.box.frame_H.CalcPoseInWorld(station.plant.GetMyContextFromRoot(self._context))
        return (X_WH.rotation().inverse() @ (p_WH_head - X_WH.translation()))[:2]

    def _stage(self) -> Stage:
        return Stage(int(self._port("task.stage")[0]))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        given = (options or {}).get("episode_seed")  # an evaluation's seed: its box pose and start (run_episode's)
        draws = SEED_DRAWS if (options or {}).get("deployed") else 0  # as a learned policy's loop draws them
        for attempt in range(1 if given is not None else RESET_ATTEMPTS):
            episode_seed = int(self.np_random.integers(2**31 - 1)) if given is None else int(given)
            try:
                self._loop.reset(self._context, episode_seed, draws)
                self._set_action(np.zeros(3))
                if self.expert_error:
                    belief = self.np_random.normal(0.0, self.expert_error, 2)
                    self._expert[0].set_belief_error(self._context, belief)
                self._simulator.Initialize()
                if self.expert_belief == "head":
                    self._expert[0].set_belief_error(self._context, self.head_belief_error())
                break
            except RuntimeError as error:  # the start posture's IK, or the first step's solver
                LOG.warning("reset: episode seed %d failed (%s); drawing another", episode_seed, error)
                if given is not None or attempt == RESET_ATTEMPTS - 1:
                    raise
        self._steps, self._reward_sum = 0, 0.0
        if self.observation_kind != "raw":
            self._memory = hole_memory(self.observation_kind, self.encoder)  # the episode's hole estimates
        if self.hole_error:
            self._believed_offset = np.array([*self.np_random.normal(0.0, self.hole_error, 2), 0.0])
        self._episode_seed = episode_seed
        return self._observation(), {"stage": self._stage().name.lower(), "episode_seed": episode_seed}

    def _set_action(self, action) -> None:
        if self._source is not None:  # else the expert decides
            self._source.get_mutable_source_value(self._source_context).set_value(action)

    def step(self, action):
        action = np.clip(np.asarray(action, dtype=float), self.action_space.low, self.action_space.high)
        self._set_action(action)
        self._steps += 1
        start = time.perf_counter()
        try:
            self._simulator.AdvanceTo(self._steps * self.scenario.control.policy_period)
        except RuntimeError as error:
            LOG.warning("step %d: the simulation failed (%s); the episode ends here", self._steps, error)
            stage, normalized = self._stage().name.lower(), self._normalized(False)
            info = {"stage": stage, "outcome": stage, "error": str(error), "normalized_reward": normalized}
            info["episode_seed"] = self._episode_seed
            return self._observation(), 0.0, False, True, info
        self.timings["physics and control"] += time.perf_counter() - start
        reward = float(self._port("task.reward")[0])
        self._reward_sum += reward
        stage = self._stage()
        stop = stop_reason(self._port("task.protective_stop"))
        completed = stage == Stage.COMPLETED and not stop
        terminated = bool(stop) or (self.end_at_completion and completed)
        if stop:
            reward += self.scenario.reward.stop_reward
        elif terminated:
            reward += self.scenario.reward.completion * self.gamma / (1 - self.gamma)
        truncated = not terminated and self._steps >= self.max_steps
        info = {
            "stage": stage.name.lower(),
            "outcome": "stopped" if stop else stage.name.lower(),
            "episode_seed": self._episode_seed,
            "steps": self._steps,
        }
        if self._expert:  # the expert's action for this step, decided at its start (PolicySystem)
            info["expert_action"] = np.array(self._port(self._expert[1]), dtype=float)
        if stop:
            info["stop"] = stop
        if terminated or truncated:
            info["normalized_reward"] = self._normalized(completed and terminated)
        return self._observation(), reward, terminated, truncated, info

    def _normalized(self, stopped_completed: bool) -> float:
        """The paper's normalised reward of the episode so far, over ``max_steps``."""
        return normalized_return(
            self._reward_sum, self._steps, self.max_steps, stopped_completed, self.scenario.reward.completion
        )

    def render(self):
        if self.render_mode == "rgb_array":
            return np.array(self._port("camera.rgb").data)
        return None


def normalised_actions(env: PegInsertionEnv, action_map: str = "linear") -> gym.Env:
    """The env with actions a in [-1, 1]^3, Δx = ``control.max_action`` · map(a) (m; ``torch_policy.ACTION_MAPS``:
    linear, or cubic), the scale sb3's Gaussian policies assume: their initial std is 1, which in metres
    would be a hundred times the action bound."""
    from vt_drake.policies.torch_policy import ACTION_MAPS

    one = np.ones(3, dtype=np.float32)
    rescaled = gym.wrappers.RescaleAction(env, -one, one)
    if action_map == "linear":
        return rescaled
    mapped = ACTION_MAPS[action_map]
    return gym.wrappers.TransformAction(
        rescaled, lambda a: mapped(np.clip(a, -1.0, 1.0)).astype(np.float32), rescaled.action_space
    )


def episode_seed(seed: int, worker: int, episode: int) -> int:
    """The Gymnasium seed of ``worker``'s ``episode``-th training episode: a function of the three alone."""
    return int(np.random.SeedSequence([seed, worker, episode]).generate_state(1)[0])


class EpisodeSeeds(gym.Wrapper):
    """Seeds every reset from (``seed``, ``worker``, the episode's number), counting from ``start``, whatever
    seed a caller passes (sb3 re-seeds its environments when it builds or loads a model): so a training run
    resumed with each worker's count of finished episodes sees the episodes a run in one stage would."""

    def __init__(self, env, seed: int, worker: int, start: int = 0):
        super().__init__(env)
        self.seed_, self.worker, self.episode = seed, worker, start

    def reset(self, *, seed=None, options=None):
        observation, info = self.env.reset(seed=episode_seed(self.seed_, self.worker, self.episode), options=options)
        self.episode += 1
        return observation, info


def training_env(normalised: bool, episode_seeds=None, worker: int = 0, action_map: str = "linear", **kwargs):
    """One environment on one core; ``episode_seeds`` = (seed, each worker's first episode number) wraps it in
    ``EpisodeSeeds`` as worker ``worker``."""
    torch.set_num_threads(1)  # one core per worker: torch's own threads would fight over them
    env = PegInsertionEnv(**kwargs)
    if episode_seeds is not None:
        env = EpisodeSeeds(env, episode_seeds[0], worker, episode_seeds[1][worker])
    return normalised_actions(env, action_map) if normalised else env


def make_vector_env(count: int, normalised: bool = False, backend: str = "subprocess", address=None, **kwargs):
    """``count`` environments, one core each: in spawned worker processes (sb3's SubprocVecEnv), or with
    ``backend="ray"`` in Ray actors (``RayVecEnv``, on this machine or the cluster at ``address``);
    ``normalised``: each wrapped by ``normalised_actions``; ``episode_seeds``: see ``training_env``."""
    import functools

    from stable_baselines3.common.vec_env import SubprocVecEnv

    workers = [functools.partial(training_env, normalised, worker=i, **kwargs) for i in range(count)]
    if backend == "ray":
        from vt_drake.rl.ray_vec_env import RayVecEnv

        return RayVecEnv(workers, address)
    if backend != "subprocess":
        raise ValueError(f"vector env backend {backend!r}: expected 'subprocess' or 'ray'")
    return SubprocVecEnv(workers, start_method="spawn")
