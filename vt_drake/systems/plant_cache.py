"""A scratch Context of a standalone plant (the controller's model), set from a joint-state input port."""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer


def declare_plant_context(system, plant, joint_state, description: str):
    """A cache entry of ``system`` holding a Context of ``plant`` at the value of the ``joint_state`` input port
    (q, v): recomputed only when that input changes, so kinematics and dynamics at one sample share one
    evaluation."""
    return system.DeclareCacheEntry(
        description,
        ValueProducer(
            allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
            calc=lambda context, value: plant.SetPositionsAndVelocities(
                value.get_mutable_value(), joint_state.Eval(context)
            ),
        ),
        {joint_state.ticket()},
    )
