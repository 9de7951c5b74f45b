"""EpisodeStatistics: what an episode took, from the plant's ground truth (peak contact force, saturation)."""

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem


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
# EpisodeStatistics' discrete state, by slot.
_PEAK, _COUNTS, _TORQUE, _STEP, _STOP, _SIZE = slice(0, 1), slice(1, 3), slice(3, 10), slice(10, 12), slice(12, 15), 15
_STEP_PEAK = slice(_STEP.stop - 1, _STEP.stop)  # the policy period's peak force, after its index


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


class EpisodeStatistics(LeafSystem):
    """Running statistics of an episode, for tables that must not hide a crash, and the protective stop.

    Every plant step (``contact_period``) it reads the plant's contact results
    and the external torque on the arm's joints (the plant's generalized contact
    forces on them: Jᵀ of every contact wrench on the arm and the peg), and keeps
    the largest magnitude of the net contact force on the peg, the largest
    |external torque| of each joint, and the largest net contact force within the
    current policy period (``policy_period``: what a step's force penalty reads).
    The first sample whose |external torque| exceeds a joint's limit (``torque_limits``,
    N·m; inf: none), or whose net contact force exceeds ``force_limit`` (N; inf:
    none), trips the protective stop: which limit, when, and the value, kept for the
    rest of the episode; the update that trips it returns ``ReachedTermination``, so the
    simulation ends there (``Simulator.AdvanceTo`` returns). Every control period it counts the samples whose torque
    command was scaled at a limit (``saturation`` > 0). Reset with the Context.

    | port                    | dir | size | units                                   | frame |
    |-------------------------|-----|------|-----------------------------------------|-------|
    | contact_results         | in  | abstract (plant's ContactResults)          | N | W |
    | saturation              | in  | 1    | — (OSC's 1 − s)                         | —     |
    | external_torque         | in  | 7    | N·m (generalized contact forces on the arm's joints) | joints |
    | peak_contact_force      | out | 1    | N (largest |net contact force| on the peg so far) | W |
    | saturation_share        | out | 1    | — (share of control samples saturated so far) | — |
    | peak_external_torque    | out | 7    | N·m (largest |external torque| per joint so far) | joints |
    | step_peak_contact_force | out | 1    | N (largest |net contact force| in this policy period) | W |
    | protective_stop         | out | 3    | [limit index into STOP_LIMITS or −1, time s, value N·m or N] | — |
    """

    def __init__(
        self,
        plant,
        peg_geometries,
        peg_body: int,
        contact_period: float,
        control_period: float,
        policy_period: float,
        torque_limits=(np.inf,) * 7,
        force_limit: float = np.inf,
    ):
        super().__init__()
        self._peg_geometries = frozenset(peg_geometries)
        self._peg_body = peg_body
        self._policy_period = policy_period
        self._torque_limits = np.asarray(torque_limits, dtype=float)
        self._force_limit = float(force_limit)
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate()
        )
        self._saturation = self.DeclareVectorInputPort("saturation", 1)
        self._external_torque = self.DeclareVectorInputPort("external_torque", 7)
        # One discrete state vector (read and written once per plant step: each access is a Python call):
        # [peak force, saturated samples, control samples, peak |torque| (7), policy period index, its peak
        # force, stop (limit index or -1, time, value)].
        initial = np.zeros(_SIZE)
        initial[_STEP.start] = -1.0
        initial[_STOP.start] = -1.0
        self.DeclareDiscreteState(initial)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("peak_contact_force", 1, self._slice(_PEAK), xd)
        self.DeclareVectorOutputPort("saturation_share", 1, self._calc_share, xd)
        self.DeclareVectorOutputPort("peak_external_torque", 7, self._slice(_TORQUE), xd)
        self.DeclareVectorOutputPort("step_peak_contact_force", 1, self._slice(_STEP_PEAK), xd)
        self.DeclareVectorOutputPort("protective_stop", 3, self._slice(_STOP), xd)
        self.DeclarePeriodicDiscreteUpdateEvent(contact_period, 0.0, self._update_contact)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._update_counts)

    @staticmethod
    def _slice(part: slice):
        return lambda context, output: output.SetFromVector(context.get_discrete_state_vector().value()[part])

    def _update_contact(self, context, discrete_state):
        # Events at one instant share ``discrete_state`` (the 200 Hz count's too): write this event's slots only.
        state = context.get_discrete_state_vector().value()
        next_state = discrete_state.get_mutable_value(0)
        force = float(
            np.linalg.norm(peg_contact_force(self._contacts.Eval(context), self._peg_geometries, self._peg_body))
        )
        torque = np.abs(self._external_torque.Eval(context))
        next_state[_PEAK] = max(state[_PEAK][0], force)
        next_state[_TORQUE] = np.maximum(state[_TORQUE], torque)
        period, step_peak = state[_STEP]
        now = float(np.floor(context.get_time() / self._policy_period + 1e-9))
        next_state[_STEP] = now, force if now != period else max(step_peak, force)
        if state[_STOP.start] < 0:
            excess = torque - self._torque_limits
            stop = None
            if force > self._force_limit:
                stop = [7.0, context.get_time(), force]
            elif excess.max() > 0:
                joint = int(np.argmax(excess / self._torque_limits))
                stop = [joint, context.get_time(), torque[joint]]
            if stop is not None:  # the simulation ends here: the simulator returns from AdvanceTo
                next_state[_STOP] = stop
                return EventStatus.ReachedTermination(self, f"protective stop ({stop_reason(stop)})")
        return EventStatus.Succeeded()

    def _update_counts(self, context, discrete_state):
        saturated, samples = context.get_discrete_state_vector().value()[_COUNTS]
        now = float(self._saturation.Eval(context)[0] > 0.0)
        discrete_state.get_mutable_value(0)[_COUNTS] = saturated + now, samples + 1.0
        return EventStatus.Succeeded()

    def _calc_share(self, context, output):
        saturated, samples = context.get_discrete_state_vector().value()[_COUNTS]
        output.SetAtIndex(0, saturated / samples if samples else 0.0)
