"""20 Hz policy systems that drive the station's ``policy.action``.

A policy is any System with an output port ``action`` (3, m, W) whose input
ports are named after the station outputs they read (``ft.wrench``, ...);
``closed_loop.build_closed_loop`` connects them by name.
"""

from pathlib import Path

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from vt_drake.policies.heuristic import HeuristicPolicy
from vt_drake.policies.random_policy import make_random_policy

POLICIES = ("heuristic", "random", "learned", "learned-locator", "learned-no-stop")
PRETRAINED = Path(__file__).resolve().parents[2] / "models" / "pretrained"
# The shipped learned policies (representation + actor), all trained on the square peg:
# ``learned``, self-supervised: every learned part trained without a simulator label (z, and its hole head on
# where the robot's completed insertions ended), cloned from a teacher that acts on that head's hole and
# searches by touch, under the protective stop (models/pretrained/square-self-supervised/README.md);
# ``learned-locator``, the earlier default, on a hole locator trained on simulator-labelled renders (a
# reference row: docs/policy.md); ``learned-no-stop``, TRPO alone on the paper's task without the stop (it
# lands at 400-1300 N: every episode stopped under it).
SHIPPED_POLICIES = {
    "learned": PRETRAINED / "square-self-supervised" / "policy.pt",
    "learned-locator": PRETRAINED / "square-full" / "policy.pt",
    "learned-no-stop": PRETRAINED / "square-full" / "policy-no-stop.pt",
}


def make_policy(name: str, scenario, stochastic: bool = False, locator_memory: int | None = None):
    """The named policy for ``scenario``, or the learned policy of a checkpoint file (``policy.pt``, the
    mean action unless ``stochastic``, its locator's memory ``locator_memory`` if given:
    ``load_checkpoint``); ``learned``, ``learned-locator`` and ``learned-no-stop`` are the shipped ones
    (``SHIPPED_POLICIES``)."""
    if name == "heuristic":
        return HeuristicPolicy(scenario)
    if name == "random":
        return make_random_policy(scenario)
    path = SHIPPED_POLICIES.get(name, Path(name))
    if path.suffix == ".pt":
        if not path.exists():
            raise FileNotFoundError(f"policy {name!r}: no checkpoint at {path}")
        from vt_drake.policies.torch_policy import make_torch_policy

        return make_torch_policy(path, scenario, stochastic, locator_memory)
    raise ValueError(f"policy {name!r}: expected one of {POLICIES} or a policy checkpoint (.pt)")


def make_constant_policy(action):
    """A policy that always commands the same Δx (m, W): holding still, pressing, probing."""
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("constant_action", ConstantVectorSource(list(action)))
    builder.ExportOutput(source.get_output_port(), "action")
    diagram = builder.Build()
    diagram.set_name("constant_policy")
    return diagram
