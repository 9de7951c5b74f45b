"""Scripted probes of the closed loop (tests and benchmarks/station_fidelity.py): a scenario with a
fixed start, and a run that logs ports at 200 Hz."""

import dataclasses

import numpy as np
from pydrake.common.schema import UniformVector
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from vt_drake.closed_loop import build_closed_loop

BOX = (0.6, 0.0)


def fixed_scenario(scenario, tip_start, box=BOX, **peg):
    """``scenario`` with the box at ``box`` (x, y) and the peg tip starting at ``tip_start`` (W, m)."""
    return dataclasses.replace(
        scenario,
        peg=dataclasses.replace(scenario.peg, **peg),
        box=dataclasses.replace(scenario.box, position=UniformVector[2](min=list(box), max=list(box))),
        robot=dataclasses.replace(scenario.robot, initial_ee_position=UniformVector[3](min=tip_start, max=tip_start)),
    )


def run_logged(scenario, policy, duration, ports, period=0.005):
    """(loop, the loop's Context, {port: samples × size}) after ``duration`` s from seed 0, ports logged every
    ``period``."""
    loop = build_closed_loop(scenario, policy)
    builder = DiagramBuilder()
    builder.AddSystem(loop.diagram)
    logs = {name: LogVectorOutput(loop.diagram.GetOutputPort(name), builder, publish_period=period) for name in ports}
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    loop.reset(context, 0)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    logged = {name: np.asarray(log.FindLog(context).data()).T for name, log in logs.items()}
    return loop, loop.diagram.GetMyContextFromRoot(context), logged
