"""TorchPolicy: the learned policy, a 2-layer MLP on the frozen representation (or the privileged state), at 20 Hz."""

import numpy as np
import torch
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import RandomSource
from pydrake.systems.sensors import ImageRgb8U
from torch import nn

from vt_drake.learning.checkpoint import FORMAT_VERSION, load_checkpoint, malformed, read_checkpoint
from vt_drake.policies.base import PolicySystem
from vt_drake.policies.observation import hole_memory, observation_ports, observation_size, observe

PORT_SIZES = {
    "ft.window": 32 * 6,
    "robot.ee_pose": 7,
    "robot.ee_velocity": 6,
    "task.peg_in_hole": 7,
    "control.target": 3,
}
# How a normalised action a in [-1, 1]^3 becomes Δx (m): ``max_action · map(a)`` after clipping a.
# "cubic" and "mixed" make slow steps easy to command and exploration noise small near a = 0 (departures
# from the paper's linear map, for the gentle landing the protective stop asks for: docs/policy.md);
# "mixed" keeps a slope of 1/4 at 0 (a³ alone has none there, and a policy starting at a ≈ 0 barely moves).
ACTION_MAPS = {"linear": lambda a: a, "cubic": lambda a: a**3, "mixed": lambda a: 0.25 * a + 0.75 * a**3}


class PolicyNetwork(nn.Module):
    """The Gaussian policy: observation -> standardised -> 2 hidden tanh layers -> mean; a learned log-std.

    It is exactly the actor of sb3's ``MlpPolicy`` that TRPO trains (``from_sb3`` copies its weights),
    which works in the normalised action space [-1, 1]^3 (see ``rl.env.normalised_actions``), behind
    sb3's ``VecNormalize`` when training normalised observations: ``obs_mean``, ``obs_std`` and
    ``obs_clip`` are its statistics (identity by default), applied as it applies them.
    ``forward`` returns mean and std in metres, the normalised values times ``max_action``.
    ``act`` is the action the policy takes (m): the normalised mean, plus std times ``noise`` when given,
    clipped to [-1, 1] as sb3's ``predict`` clips it, through ``action_map`` (``ACTION_MAPS``), times
    ``max_action``; with the linear map that is the clipped mean (+ std · noise) in metres.
    """

    def __init__(self, obs_dim: int = 128, hidden: int = 64, max_action: float = 0.01, action_map: str = "linear"):
        super().__init__()
        if action_map not in ACTION_MAPS:
            raise ValueError(f"action_map {action_map!r}: expected one of {sorted(ACTION_MAPS)}")
        self.max_action, self.action_map = max_action, action_map
        self.policy_net = nn.Sequential(nn.Linear(obs_dim, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh())
        self.action_net = nn.Linear(hidden, 3)
        self.log_std = nn.Parameter(torch.zeros(3))  # sb3's initial value
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))
        self.register_buffer("obs_clip", torch.tensor(float("inf")))

    def forward(self, observation):
        """(mean, std) in metres."""
        x = ((observation - self.obs_mean) / self.obs_std).clamp(-self.obs_clip, self.obs_clip)
        mean = self.action_net(self.policy_net(x))
        return self.max_action * mean, self.max_action * self.log_std.exp().expand(len(observation), 3)

    def act(self, observation: np.ndarray, noise: np.ndarray | None = None) -> np.ndarray:
        """Δx (m) for one observation: the mean action, or a sample with standard-normal ``noise`` (3)."""
        mean, std = self(torch.from_numpy(np.asarray(observation, dtype=np.float32))[None])
        a = mean[0].numpy().astype(float) / self.max_action
        if noise is not None:
            a = a + std[0].numpy().astype(float) / self.max_action * np.asarray(noise, dtype=float)
        return self.max_action * ACTION_MAPS[self.action_map](np.clip(a, -1.0, 1.0))

    @classmethod
    def from_sb3(cls, policy, max_action: float, normalizer=None, action_map: str = "linear") -> "PolicyNetwork":
        """The actor of a trained sb3 ``ActorCriticPolicy`` (``model.policy``) with net_arch [h, h],
        with the observation statistics of a ``VecNormalize`` (``normalizer``) if it trained behind one."""
        first = policy.mlp_extractor.policy_net[0]
        network = cls(first.in_features, first.out_features, max_action, action_map)
        network.policy_net.load_state_dict(policy.mlp_extractor.policy_net.state_dict())
        network.action_net.load_state_dict(policy.action_net.state_dict())
        with torch.no_grad():
            network.log_std.copy_(policy.log_std)
            if normalizer is not None and normalizer.norm_obs:
                statistics = normalizer.obs_rms
                network.obs_mean.copy_(torch.as_tensor(statistics.mean, dtype=torch.float32))
                std = np.sqrt(statistics.var + normalizer.epsilon)
                network.obs_std.copy_(torch.as_tensor(std, dtype=torch.float32))
                network.obs_clip.fill_(float(normalizer.clip_obs))
        return network.cpu()


def save_policy(path, representation_checkpoint, network: PolicyNetwork, observation: str = "representation") -> None:
    """A policy checkpoint: the representation's checkpoint contents (none for ``state``), the observation
    kind (``policies.observation``) and the policy network."""
    state = {}
    if representation_checkpoint is not None:
        state = read_checkpoint(representation_checkpoint)
    state["format"] = FORMAT_VERSION
    state["policy"] = {
        "state": network.state_dict(),
        "max_action": network.max_action,
        "action_map": network.action_map,
        "hidden": network.action_net.in_features,
        "obs_dim": network.policy_net[0].in_features,
        "observation": observation,
    }
    torch.save(state, path)


def load_policy(path, locator_memory: int | None = None) -> tuple[PolicyNetwork, object, str]:
    """(network, representation model or None, observation kind) of a ``save_policy`` checkpoint;
    ``locator_memory``: ``load_checkpoint``'s."""
    state = read_checkpoint(path)
    if "policy" not in state:
        raise ValueError(f"{path}: not a policy checkpoint (no 'policy' entry; vt-train-policy writes policy.pt)")
    policy = state["policy"]
    model = load_checkpoint(path, locator_memory=locator_memory)[0].eval() if "model" in state else None
    with malformed(path):
        network = PolicyNetwork(
            policy["obs_dim"], policy["hidden"], policy["max_action"], policy.get("action_map", "linear")
        )
        network.load_state_dict(policy["state"])
        return network.eval(), model, policy["observation"]


class TorchPolicy(PolicySystem):
    """Every policy period: the observation (``policies.observation``: the frozen representation's z,
    z beside proprio, or the privileged state), then Δx = mean + std · noise (``stochastic``) or the mean.

    The noise comes from a Drake RandomSource in ``make_torch_policy``'s diagram, so it
    is seeded by the Context and runs repeat exactly. Input ports are those the
    checkpoint's observation reads (no camera for a policy without vision):

    | port              | dir | size      | units                        | frame |
    |-------------------|-----|-----------|------------------------------|-------|
    | camera.rgb        | in  | 128×128×3 | 0-255                        | camera |
    | ft.window         | in  | 32·6      | N, N·m                       | S |
    | robot.ee_pose     | in  | 7         | m, quaternion wxyz           | W     |
    | robot.ee_velocity | in  | 6         | m/s, rad/s                   | W     |
    | task.peg_in_hole  | in  | 7         | m, quaternion (``state`` only: ground truth) | H |
    | control.target    | in  | 3         | m (the lead kinds only: the generator's target) | W |
    | noise             | in  | 3         | standard normal              | —     |
    | action            | out | 3         | m (Δx per step)              | W     |
    | features          | out | obs size  | — (the observation the action came from) | — |

    ``features`` is discrete state set with the action at each decision, so
    recording it (``/policy/features``) shows exactly what the policy saw.
    """

    def __init__(self, checkpoint, period: float, stochastic: bool = False, locator_memory: int | None = None):
        super().__init__(period)
        self.network, self.model, self.observation = load_policy(checkpoint, locator_memory)
        self.stochastic = stochastic
        self._inputs = {}
        for name in observation_ports(self.observation, self.model):
            if name == "camera.rgb":
                self._inputs[name] = self.DeclareAbstractInputPort(name, AbstractValue.Make(ImageRgb8U(128, 128)))
            else:
                self._inputs[name] = self.DeclareVectorInputPort(name, PORT_SIZES[name])
        self._noise = self.DeclareVectorInputPort("noise", 3)
        self._features_state = self.DeclareDiscreteState(observation_size(self.observation, self.model))
        self.DeclareStateOutputPort("features", self._features_state)
        memory = hole_memory(self.observation, self.model)  # the episode's hole estimates, in the Context
        self._memory_state = None if memory is None else self.DeclareDiscreteState(memory.ravel().astype(float))

    @torch.no_grad()
    def act(self, context, state):
        values = {name: port.Eval(context) for name, port in self._inputs.items()}
        if "camera.rgb" in values:
            values["camera.rgb"] = values["camera.rgb"].data
        memory = None
        if self._memory_state is not None:
            memory = context.get_discrete_state(self._memory_state).get_value().reshape(-1, 2).astype(np.float32)
        features = observe(self.observation, values, self.model, memory)
        state.get_mutable_discrete_state(self._features_state).SetFromVector(features.astype(float))
        if memory is not None:
            state.get_mutable_discrete_state(self._memory_state).SetFromVector(memory.ravel().astype(float))
        return self.network.act(features, self._noise.Eval(context) if self.stochastic else None)


SEED_DRAWS = 1  # numbers the noise source takes from an episode's generator (ClosedLoop.reset), stochastic or not


def make_torch_policy(checkpoint, scenario, stochastic: bool = False, locator_memory: int | None = None):
    """Diagram: Drake RandomSource (Gaussian, re-drawn every policy period) -> TorchPolicy (``locator_memory``:
    ``load_checkpoint``'s)."""
    period = scenario.control.policy_period
    builder = DiagramBuilder()
    noise = builder.AddNamedSystem("noise", RandomSource(RandomDistribution.kGaussian, 3, period))
    policy = builder.AddNamedSystem("torch_policy", TorchPolicy(checkpoint, period, stochastic, locator_memory))
    builder.Connect(noise.get_output_port(), policy.GetInputPort("noise"))
    for name in policy._inputs:
        builder.ExportInput(policy.GetInputPort(name), name)
    builder.ExportOutput(policy.GetOutputPort("action"), "action")
    builder.ExportOutput(policy.GetOutputPort("features"), "features")
    diagram = builder.Build()
    diagram.set_name("torch_policy")
    return diagram
