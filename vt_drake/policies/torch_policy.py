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
    """z (128) -> 2-layer MLP -> the Gaussian's mean Δx (bounded by tanh to ±max_action); a learned log-std."""

    def __init__(self, z_dim: int = 128, hidden: int = 64, max_action: float = 0.01):
        super().__init__()
        self.max_action = max_action
        self.mean = nn.Sequential(nn.Linear(z_dim, hidden), nn.Tanh(), nn.Linear(hidden, 3), nn.Tanh())
        self.log_std = nn.Parameter(torch.full((3,), np.log(0.3)))

    def forward(self, z):
        """(mean, std) in metres."""
        return self.max_action * self.mean(z), self.max_action * self.log_std.exp().expand(len(z), 3)


def save_policy(path, representation_checkpoint, network: PolicyNetwork) -> None:
    """A policy checkpoint: the representation's checkpoint file contents plus the policy network."""
    state = torch.load(representation_checkpoint, map_location="cpu", weights_only=False)
    state["policy"] = {"state": network.state_dict(), "max_action": network.max_action}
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
    """

    def __init__(self, checkpoint, period: float, stochastic: bool = False):
        super().__init__(period)
        self.model, state = load_checkpoint(checkpoint)
        self.model.eval()
        policy = state["policy"]
        self.network = PolicyNetwork(max_action=policy["max_action"])
        self.network.load_state_dict(policy["state"])
        self.network.eval()
        self.stochastic = stochastic
        self._rgb = self.DeclareAbstractInputPort("camera.rgb", AbstractValue.Make(ImageRgb8U(128, 128)))
        self._ft = self.DeclareVectorInputPort("ft.window", 32 * 6)
        self._pose = self.DeclareVectorInputPort("robot.ee_pose", 7)
        self._velocity = self.DeclareVectorInputPort("robot.ee_velocity", 6)
        self._noise = self.DeclareVectorInputPort("noise", 3)

    @torch.no_grad()
    def features(self, context) -> torch.Tensor:
        image = torch.from_numpy(np.ascontiguousarray(self._rgb.Eval(context).data.transpose(2, 0, 1))).float() / 255
        ft = self._ft.Eval(context).reshape(32, 6).astype(np.float32)
        proprio = np.concatenate([self._pose.Eval(context), self._velocity.Eval(context)]).astype(np.float32)
        return self.model.encode(image[None], torch.from_numpy(ft)[None], torch.from_numpy(proprio)[None])

    @torch.no_grad()
    def act(self, context, state):
        mean, std = self.network(self.features(context))
        action = mean[0].numpy().astype(float)
        if self.stochastic:
            action = action + std[0].numpy() * self._noise.Eval(context)
        return action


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
    diagram = builder.Build()
    diagram.set_name("torch_policy")
    return diagram
