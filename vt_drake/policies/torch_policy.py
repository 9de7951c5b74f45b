"""TorchPolicy: the learned policy, a 2-layer MLP on the frozen representation, at 20 Hz."""

import numpy as np
import torch
from pydrake.common import RandomDistribution
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import RandomSource
from pydrake.systems.sensors import ImageRgb8U
from torch import nn

from vt_drake.learning.train import load_checkpoint
from vt_drake.policies.base import PolicySystem


class PolicyNetwork(nn.Module):
    """The Gaussian policy: z (128) -> 2 hidden tanh layers -> mean; a state-independent learned log-std.

    It is exactly the actor of sb3's ``MlpPolicy`` that TRPO trains (``from_sb3`` copies its weights),
    which works in the normalised action space [-1, 1]^3 (see ``rl.env.normalised_actions``):
    ``forward`` returns mean and std in metres, the normalised values times ``max_action``.
    A sampled or mean action is then clipped to ±max_action, as sb3's ``predict`` clips it.
    """

    def __init__(self, z_dim: int = 128, hidden: int = 64, max_action: float = 0.01):
        super().__init__()
        self.max_action = max_action
        self.policy_net = nn.Sequential(nn.Linear(z_dim, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh())
        self.action_net = nn.Linear(hidden, 3)
        self.log_std = nn.Parameter(torch.zeros(3))  # sb3's initial value

    def forward(self, z):
        """(mean, std) in metres."""
        mean = self.action_net(self.policy_net(z))
        return self.max_action * mean, self.max_action * self.log_std.exp().expand(len(z), 3)

    @classmethod
    def from_sb3(cls, policy, max_action: float) -> "PolicyNetwork":
        """The actor of a trained sb3 ``ActorCriticPolicy`` (``model.policy``) with net_arch [h, h]."""
        first = policy.mlp_extractor.policy_net[0]
        network = cls(first.in_features, first.out_features, max_action)
        network.policy_net.load_state_dict(policy.mlp_extractor.policy_net.state_dict())
        network.action_net.load_state_dict(policy.action_net.state_dict())
        with torch.no_grad():
            network.log_std.copy_(policy.log_std)
        return network.cpu()


def save_policy(path, representation_checkpoint, network: PolicyNetwork) -> None:
    """A policy checkpoint: the representation's checkpoint file contents plus the policy network."""
    state = torch.load(representation_checkpoint, map_location="cpu", weights_only=False)
    hidden = network.action_net.in_features
    state["policy"] = {"state": network.state_dict(), "max_action": network.max_action, "hidden": hidden}
    torch.save(state, path)


class TorchPolicy(PolicySystem):
    """Every policy period: encode (camera.rgb, ft.window, proprio) with the frozen representation,
    then Δx = mean + std · noise (``stochastic``) or the mean.

    The noise comes from a Drake RandomSource in ``make_torch_policy``'s diagram, so it
    is seeded by the Context and runs repeat exactly.

    | port              | dir | size      | units                        | frame |
    |-------------------|-----|-----------|------------------------------|-------|
    | camera.rgb        | in  | 128×128×3 | 0-255                        | camera |
    | ft.window         | in  | 32·6      | N, N·m                       | S |
    | robot.ee_pose     | in  | 7         | m, quaternion wxyz           | W     |
    | robot.ee_velocity | in  | 6         | m/s, rad/s                   | W     |
    | noise             | in  | 3         | standard normal              | —     |
    | action            | out | 3         | m (Δx per step)              | W     |
    | features          | out | z_dim     | — (the representation z the action came from) | — |

    ``features`` is discrete state set with the action at each decision, so
    recording it (``/policy/features``) shows exactly what the policy saw.
    """

    def __init__(self, checkpoint, period: float, stochastic: bool = False):
        super().__init__(period)
        self.model, state = load_checkpoint(checkpoint)
        self.model.eval()
        policy = state["policy"]
        self.network = PolicyNetwork(self.model.config.z_dim, policy["hidden"], policy["max_action"])
        self.network.load_state_dict(policy["state"])
        self.network.eval()
        self.stochastic = stochastic
        self._rgb = self.DeclareAbstractInputPort("camera.rgb", AbstractValue.Make(ImageRgb8U(128, 128)))
        self._ft = self.DeclareVectorInputPort("ft.window", 32 * 6)
        self._pose = self.DeclareVectorInputPort("robot.ee_pose", 7)
        self._velocity = self.DeclareVectorInputPort("robot.ee_velocity", 6)
        self._noise = self.DeclareVectorInputPort("noise", 3)
        self._features_state = self.DeclareDiscreteState(self.model.config.z_dim)
        self.DeclareStateOutputPort("features", self._features_state)

    @torch.no_grad()
    def act(self, context, state):
        z = self.model.encode_observation(
            self._rgb.Eval(context).data, self._ft.Eval(context), self._pose.Eval(context), self._velocity.Eval(context)
        )
        state.get_mutable_discrete_state(self._features_state).SetFromVector(z.astype(float))
        mean, std = self.network(torch.from_numpy(z)[None])
        action = mean[0].numpy().astype(float)
        if self.stochastic:
            action = action + std[0].numpy() * self._noise.Eval(context)
        return np.clip(action, -self.network.max_action, self.network.max_action)


def make_torch_policy(checkpoint, scenario, stochastic: bool = False):
    """Diagram: Drake RandomSource (Gaussian, re-drawn every policy period) -> TorchPolicy."""
    period = scenario.control.policy_period
    builder = DiagramBuilder()
    noise = builder.AddNamedSystem("noise", RandomSource(RandomDistribution.kGaussian, 3, period))
    policy = builder.AddNamedSystem("torch_policy", TorchPolicy(checkpoint, period, stochastic))
    builder.Connect(noise.get_output_port(), policy.GetInputPort("noise"))
    for name in ("camera.rgb", "ft.window", "robot.ee_pose", "robot.ee_velocity"):
        builder.ExportInput(policy.GetInputPort(name), name)
    builder.ExportOutput(policy.GetOutputPort("action"), "action")
    builder.ExportOutput(policy.GetOutputPort("features"), "features")
    diagram = builder.Build()
    diagram.set_name("torch_policy")
    return diagram
