"""What an episode took, from the plant's ground truth: the net contact force on the peg, and the protective
stop's limits and their words (``PlantMonitor`` keeps the statistics; ``DriverMonitor`` the hardware's stop)."""

import numpy as np


def peg_contact_force(results, peg_geometries, peg_body: int) -> np.ndarray:
    """Net contact force on the peg (N, W) in a ``ContactResults``: hydroelastic surfaces and point pairs."""
    force = np.zeros(3)
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        f = info.F_Ac_W().translational()  # on the body of geometry M
        if surface.id_M() in peg_geometries:
            force += f
        elif surface.id_N() in peg_geometries:
            force -= f
    for i in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(i)
        if int(info.bodyB_index()) == peg_body:
            force += info.contact_force()  # on body B
        elif int(info.bodyA_index()) == peg_body:
            force -= info.contact_force()
    return force


# Names of the limits a protective stop reports (``protective_stop``'s index): the joints, then the force,
# then (hardware: systems/driver_monitor.py) the driver's status stream lost, its value the status's age (s).
STOP_LIMITS = tuple(f"joint {j}" for j in range(1, 8)) + ("contact force", "driver status lost")
STATUS_LOST = STOP_LIMITS.index("driver status lost")


def stop_reason(stop) -> str | None:
    """A ``protective_stop`` value as words: ``"joint 2: 61.3 N·m at 1.234 s"``; None when it has not tripped."""
    index, time, value = stop
    if index < 0:
        return None
    limit = STOP_LIMITS[int(index)]
    if index == STATUS_LOST:
        return f"{limit}: none for {1000 * value:.0f} ms at {time:.3f} s"
    unit = "N" if limit == "contact force" else "N·m"
    return f"{limit}: {value:.1f} {unit} at {time:.3f} s"
