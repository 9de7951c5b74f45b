"""20 Hz policy systems that drive the station's ``policy.action``.

A policy is any System with an output port ``action`` (3, m, W) whose input
ports are named after the station outputs they read (``ft.wrench``, ...);
``closed_loop.build_closed_loop`` connects them by name.
"""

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
