"""20 Hz policy systems that drive the station's ``policy.action``.

A policy is any System with an output port ``action`` (3, m, W) whose input
ports are named after the station outputs they read (``ft.wrench``, ...);
``closed_loop.build_closed_loop`` connects them by name.
"""

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vt_drake.policies.heuristic import HeuristicPolicy
from vt_drake.policies.random_policy import make_random_policy

POLICIES = ("heuristic", "random")


def make_policy(name: str, scenario):
    """The named policy for ``scenario``."""
    if name == "heuristic":
        return HeuristicPolicy(scenario)
    if name == "random":
        return make_random_policy(scenario)
    raise ValueError(f"policy {name!r}: expected one of {POLICIES}")


def make_constant_policy(action):
    """A policy that always commands the same Δx (m, W): holding still, pressing, probing."""
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("constant_action", ConstantVectorSource(list(action)))
    builder.ExportOutput(source.get_output_port(), "action")
    diagram = builder.Build()
    diagram.set_name("constant_policy")
    return diagram
