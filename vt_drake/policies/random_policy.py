"""The random policy: uniform displacements, seeded by the Context."""

from pydrake.common import RandomDistribution
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import RandomSource

from vt_drake.policies.base import PolicySystem


class UniformAction(PolicySystem):
    """Maps a uniform sample u ∈ [0, 1)³ to Δx = max_action · (2u − 1).

    | port   | dir | size | units           | frame |
    |--------|-----|------|-----------------|-------|
    | sample | in  | 3    | — (uniform [0, 1)) | —  |
    | action | out | 3    | m (Δx per step) | W     |
    """

    def __init__(self, period: float, max_action: float):
        super().__init__(period)
        self._max_action = max_action
        self._sample = self.DeclareVectorInputPort("sample", 3)

    def act(self, context, state):
        return self._max_action * (2 * self._sample.Eval(context) - 1)


def make_random_policy(scenario):
    """Diagram: Drake's RandomSource (re-drawn every policy period) -> UniformAction.

    The RandomSource's seed is part of the Context, so
    ``Diagram.SetRandomContext`` with a seeded generator makes runs repeatable.
    """
    period, bound = scenario.control.policy_period, scenario.control.max_action
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("uniform_source", RandomSource(RandomDistribution.kUniform, 3, period))
    action = builder.AddNamedSystem("uniform_action", UniformAction(period, bound))
    builder.Connect(source.get_output_port(), action.GetInputPort("sample"))
    builder.ExportOutput(action.GetOutputPort("action"), "action")
    diagram = builder.Build()
    diagram.set_name("random_policy")
    return diagram
