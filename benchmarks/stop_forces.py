"""The protective stop's limits as forces at the peg tip, at completed insertion poses (docs/station.md).

  python benchmarks/stop_forces.py

For the hole at the corners and the centre of the box's distribution, the arm posture with the tip at the
hole's bottom (the station's IK, peg pointing down) and the tip's translational Jacobian J_v: a force F at
the tip loads joint j with (J_vᵀ F)_j, so the stop trips at |F| = limit_j / |(J_vᵀ u)_j| for the joint
that reaches its limit first, u the force's direction (down; sideways in x and y).
"""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from vt_drake.scenario import load_scenario
from vt_drake.station import build_station


def tip_force_limits(station, p_WE, limits) -> dict[str, tuple[float, int]]:
    """Per direction, the tip force (N) at which the first joint (1-7) reaches its limit at pose p_WE."""
    plant = station.controller_plant
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, station.solve_initial_posture(p_WE))
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, station.controller_arm.frame_E, np.zeros(3), plant.world_frame(),
        plant.world_frame(),
    )  # fmt: skip
    out = {}
    for name, u in {"down": [0, 0, -1.0], "sideways x": [1.0, 0, 0], "sideways y": [0, 1.0, 0]}.items():
        per_joint = np.abs(J.T @ np.asarray(u))
        force = limits / np.maximum(per_joint, 1e-12)
        out[name] = (float(force.min()), int(force.argmin()) + 1)
    return out


def main():
    scenario = load_scenario("square")
    station = build_station(scenario)
    limits = np.asarray(scenario.safety.external_torque_limits)
    low, high = scenario.box.position.min, scenario.box.position.max
    holes = [[x, y] for x in (low[0], high[0]) for y in (low[1], high[1])] + [[(low[0] + high[0]) / 2, 0.0]]
    print(f"limits (N·m, joints 1-7): {limits.tolist()}")
    print("hole (x, y) m      down: N (joint)   sideways x: N (joint)   sideways y: N (joint)")
    for x, y in holes:
        bottom = scenario.box.bottom_thickness  # the tip at the hole's bottom, in W (z up from the table)
        result = tip_force_limits(station, np.array([x, y, bottom]), limits)
        print(f"({x:.2f}, {y:+.2f})      " + "   ".join(f"{f:7.1f} ({j})        " for f, j in result.values()))


if __name__ == "__main__":
    main()
