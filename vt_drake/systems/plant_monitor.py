"""PlantMonitor: the wrist F/T sensor and the episode's statistics, from one read of the plant per plant step."""

import math

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from vt_drake.systems.episode_statistics import peg_contact_force, stop_reason
from vt_drake.systems.force_torque_sensor import ForceTorqueReading, oldest_first

# The statistics' slots in the state vector, after the F/T ring and its count (``PlantMonitor._stats``).
_PEAK, _COUNTS, _TORQUE, _STEP, _STOP, _STATS = slice(0, 1), slice(1, 3), slice(3, 10), slice(10, 12), slice(12, 15), 15
_STEP_PEAK = slice(_STEP.stop - 1, _STEP.stop)  # the policy period's peak force, after its index


class PlantMonitor(LeafSystem):
    """What the station samples from the plant at 1 kHz, in one Python update per sample: the wrist F/T
    sensor's window (``ForceTorqueReading``) and the episode's statistics and protective stop.

    F/T: every ``ft_period`` it keeps the weld's reaction F_PS_S and the peg's weight in S (a ring of the last
    W raw samples and their count); the readings are computed from the ring when an output is evaluated.
    ``window`` is the last W readings, oldest first (rows not yet sampled read 0); ``wrench`` the newest.

    Statistics: every ``contact_period`` (the plant step) it reads the plant's contact results and the
    external torque on the arm's joints (the plant's generalized contact forces on them: Jᵀ of every contact
    wrench on the arm and the peg), and keeps the largest magnitude of the net contact force on the peg
    (``peg_contact_force``), the largest |external torque| of each joint, and the largest net contact force
    within the current policy period (``policy_period``: what a step's force penalty reads); while the plant's
    generalized contact forces on the arm (``contact_torque``) are all zero, nothing touches the arm or the peg
    and the net force is 0 without evaluating the contact results (their cost is most of a free-space
    sample's). The first sample
    whose |external torque| exceeds a joint's limit (``torque_limits``, N·m; inf: none), or whose net contact
    force exceeds ``force_limit`` (N; inf: none), trips the protective stop: which limit (an index into
    ``STOP_LIMITS``), when, and the value, kept for the rest of the episode; the update that trips it returns
    ``ReachedTermination``, so the simulation ends there (``Simulator.AdvanceTo`` returns). Every control
    period it counts the samples whose torque command was scaled at a limit (``saturation`` > 0).

    When the two periods are equal (the station's: 1 ms) one update reads everything; the state is one vector
    (the ring, the count, then the statistics' 15 slots), read and written once per sample, since each access
    and each event is a Python call. Reset with the Context.

    | port                    | dir | size | units                                   | frame |
    |-------------------------|-----|------|-----------------------------------------|-------|
    | reaction_forces         | in  | abstract (plant's per-joint SpatialForce)  | N, N·m | joint frames |
    | body_poses              | in  | abstract (plant's per-body RigidTransform) | m | W |
    | contact_results         | in  | abstract (plant's ContactResults)          | N | W |
    | saturation              | in  | 1    | — (OSC's 1 − s)                         | —     |
    | external_torque         | in  | 7    | N·m (what the stop reads: contact_torque, or a driver's) | joints |
    | contact_torque          | in  | 7    | N·m (the plant's generalized contact forces on the arm's joints) | joints |
    | wrench                  | out | 6    | N, N·m (f_x f_y f_z τ_x τ_y τ_z)        | S     |
    | window                  | out | 6·W  | N, N·m, row-major W×6, oldest row first | S     |
    | peak_contact_force      | out | 1    | N (largest |net contact force| on the peg so far) | W |
    | saturation_share        | out | 1    | — (share of control samples saturated so far) | — |
    | peak_external_torque    | out | 7    | N·m (largest |external torque| per joint so far) | joints |
    | step_peak_contact_force | out | 1    | N (largest |net contact force| in this policy period) | W |
    | protective_stop         | out | 3    | [limit index into STOP_LIMITS or −1, time s, value N·m or N] | — |
    """

    def __init__(
        self,
        plant,
        weld,
        ft_period: float,
        window: int,
        peg_geometries,
        contact_period: float,
        control_period: float,
        policy_period: float,
        torque_limits=(np.inf,) * 7,
        force_limit: float = np.inf,
    ):
        """``weld``: the WeldJoint whose child frame is the peg body frame P = S."""
        super().__init__()
        self._reading = ForceTorqueReading(plant, weld)
        self._weld = int(weld.index())  # the reaction port is indexed by JointIndex
        self._peg = int(weld.child_body().index())
        self._size = window
        self._raw = ForceTorqueReading.RAW
        self._count = self._raw * window  # the state's slot of the F/T samples taken
        self._stats = self._count + 1  # where the statistics' slots begin
        self._peg_geometries = frozenset(peg_geometries)
        self._policy_period = policy_period
        self._torque_limits = np.asarray(torque_limits, dtype=float)
        self._force_limit = float(force_limit)
        self._reaction = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate()
        )
        self._poses = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate()
        )
        self._saturation = self.DeclareVectorInputPort("saturation", 1)
        self._external_torque = self.DeclareVectorInputPort("external_torque", 7)
        self._contact_torque = self.DeclareVectorInputPort("contact_torque", 7)
        initial = np.zeros(self._stats + _STATS)
        initial[self._stats + _STEP.start] = -1.0
        initial[self._stats + _STOP.start] = -1.0
        self.DeclareDiscreteState(initial)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("wrench", 6, self._calc_wrench, xd)
        self.DeclareVectorOutputPort(
            "window", 6 * window, lambda c, out: out.SetFromVector(self.readings(c).ravel()), xd
        )
        self.DeclareVectorOutputPort("peak_contact_force", 1, self._slice(_PEAK), xd)
        self.DeclareVectorOutputPort("saturation_share", 1, self._calc_share, xd)
        self.DeclareVectorOutputPort("peak_external_torque", 7, self._slice(_TORQUE), xd)
        self.DeclareVectorOutputPort("step_peak_contact_force", 1, self._slice(_STEP_PEAK), xd)
        self.DeclareVectorOutputPort("protective_stop", 3, self._slice(_STOP), xd)
        if ft_period == contact_period:
            self.DeclarePeriodicDiscreteUpdateEvent(contact_period, 0.0, self._sample_both)
        else:
            self.DeclarePeriodicDiscreteUpdateEvent(ft_period, 0.0, self._sample_ft)
            self.DeclarePeriodicDiscreteUpdateEvent(contact_period, 0.0, self._sample_contact)
        self.DeclarePeriodicDiscreteUpdateEvent(control_period, 0.0, self._update_counts)

    def _slice(self, part: slice):
        part = slice(self._stats + part.start, self._stats + part.stop)
        return lambda context, output: output.SetFromVector(context.get_discrete_state_vector().value()[part])

    def readings(self, context) -> np.ndarray:
        """The F/T window's readings (W×6), oldest first."""
        state = context.get_discrete_state_vector().value()
        ring = state[: self._count].reshape(self._size, self._raw)
        return self._reading.of(oldest_first(ring, int(state[self._count])))

    def _calc_wrench(self, context, output):
        state = context.get_discrete_state_vector().value()
        newest = (int(state[self._count]) - 1) % self._size  # row W−1 before the first sample: all rows are 0
        output.SetFromVector(self._reading.of(state[newest * self._raw : (newest + 1) * self._raw]))

    def _sample_both(self, context, discrete_state):
        next_state = discrete_state.get_mutable_value(0)
        self._sample_ft(context, discrete_state, next_state)
        return self._sample_contact(context, discrete_state, next_state)

    def _sample_ft(self, context, discrete_state, next_state=None):
        if next_state is None:
            next_state = discrete_state.get_mutable_value(0)
        count = int(next_state[self._count])
        row = self._raw * (count % self._size)
        next_state[row : row + 6] = self._reaction.Eval(context)[self._weld].get_coeffs()
        next_state[row + 6 : row + self._raw] = self._reading.weight_in_S(self._poses.Eval(context)[self._peg])
        next_state[self._count] = count + 1
        return EventStatus.Succeeded()

    def _sample_contact(self, context, discrete_state, next_state=None):
        # Events at one instant share ``discrete_state`` (the 200 Hz count's too): write this event's slots only.
        if next_state is None:
            next_state = discrete_state.get_mutable_value(0)
        stats = self._stats
        state = context.get_discrete_state_vector().value()[stats:]
        if self._contact_torque.Eval(context).any():
            force_W = peg_contact_force(self._contacts.Eval(context), self._peg_geometries, self._peg)
            force = math.sqrt(force_W.dot(force_W))  # np.linalg.norm's arithmetic
        else:  # nothing touches the arm or the peg: the contact results (a costly output) are not read
            force = 0.0
        torque = np.abs(self._external_torque.Eval(context))
        next_state[stats + _PEAK.start] = max(state[_PEAK.start], force)
        next_state[stats + _TORQUE.start : stats + _TORQUE.stop] = np.maximum(state[_TORQUE], torque)
        period, step_peak = state[_STEP]
        now = float(math.floor(context.get_time() / self._policy_period + 1e-9))
        next_state[stats + _STEP.start : stats + _STEP.stop] = now, force if now != period else max(step_peak, force)
        if state[_STOP.start] < 0:
            excess = torque - self._torque_limits
            stop = None
            if force > self._force_limit:
                stop = [7.0, context.get_time(), force]
            elif excess.max() > 0:
                joint = int(np.argmax(excess / self._torque_limits))
                stop = [joint, context.get_time(), torque[joint]]
            if stop is not None:  # the simulation ends here: the simulator returns from AdvanceTo
                next_state[stats + _STOP.start : stats + _STOP.stop] = stop
                return EventStatus.ReachedTermination(self, f"protective stop ({stop_reason(stop)})")
        return EventStatus.Succeeded()

    def _update_counts(self, context, discrete_state):
        counts = slice(self._stats + _COUNTS.start, self._stats + _COUNTS.stop)
        saturated, samples = context.get_discrete_state_vector().value()[counts]
        now = float(self._saturation.Eval(context)[0] > 0.0)
        discrete_state.get_mutable_value(0)[counts] = saturated + now, samples + 1.0
        return EventStatus.Succeeded()

    def _calc_share(self, context, output):
        counts = slice(self._stats + _COUNTS.start, self._stats + _COUNTS.stop)
        saturated, samples = context.get_discrete_state_vector().value()[counts]
        output.SetAtIndex(0, saturated / samples if samples else 0.0)
