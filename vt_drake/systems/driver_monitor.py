"""DriverMonitor: the arm side's view of the iiwa driver: its status stream and its external torques."""

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from vt_drake.systems.episode_statistics import STATUS_LOST, stop_reason


class DriverMonitor(LeafSystem):
    """Ends the episode when the driver can no longer be trusted to hold the arm, as the real driver's stop
    does on its side.

    Every ``period`` (the status period) it reads the newest status's stamp and external torques; a stamp that
    differs from the last one is a new status, arrived now (by this side's clock: the driver stamps with its
    own). The episode stops (``protective_stop`` set, the update returns ``ReachedTermination``: the
    simulation ends, so nothing more is commanded) at the first sample where

    - no new status has arrived for more than ``timeout`` s (the real driver publishes no status once it has
      thrown "unsafe state", nor when its FRI session is lost: the value is that time, s), or
    - a status's |external torque| exceeds a joint's limit (``torque_limits``, the driver's: a driver set with
      higher limits still stops this episode).

    It also keeps the largest |external torque| of each joint seen in a status. Reset with the Context; until
    the first status it waits (an episode starts on a status: ``hardware.Bridge``, vt-robot).

    | port                 | dir | size | units                                   | frame  |
    |----------------------|-----|------|-----------------------------------------|--------|
    | status_time          | in  | 1    | s (the newest status's stamp; −1: none) | driver clock |
    | torque_external      | in  | 7    | N·m (the newest status's estimate)      | joints |
    | peak_external_torque | out | 7    | N·m (largest |external torque| so far)  | joints |
    | protective_stop      | out | 3    | [STOP_LIMITS index (0-6 joints, ``STATUS_LOST``) or −1, time s, value] | — |
    """

    def __init__(self, period: float, timeout: float, torque_limits):
        super().__init__()
        self._timeout = timeout
        self._limits = np.asarray(torque_limits, dtype=float)
        self._time = self.DeclareVectorInputPort("status_time", 1)
        self._external = self.DeclareVectorInputPort("torque_external", 7)
        initial = np.zeros(12)
        initial[7] = -1.0  # [peak |τ| (7), stop (3), the newest status's stamp, the time it arrived]
        initial[10] = -1.0
        self.DeclareDiscreteState(initial)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("peak_external_torque", 7, lambda c, o: o.SetFromVector(self._xd(c)[:7]), xd)
        self.DeclareVectorOutputPort("protective_stop", 3, lambda c, o: o.SetFromVector(self._xd(c)[7:10]), xd)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    @staticmethod
    def _xd(context) -> np.ndarray:
        return context.get_discrete_state_vector().value()

    def _update(self, context, discrete_state):
        state = self._xd(context)
        if state[7] >= 0:
            return EventStatus.DidNothing()
        now, stamp = context.get_time(), self._time.Eval(context)[0]
        if stamp < 0:
            return EventStatus.DidNothing()  # no status yet
        torque = np.abs(self._external.Eval(context))
        next_state = discrete_state.get_mutable_value(0)
        next_state[:7] = np.maximum(state[:7], torque)
        if stamp != state[10]:
            next_state[10:] = stamp, now
        silent = now - next_state[11]
        excess = torque - self._limits
        stop = None
        if silent > self._timeout + 1e-9:
            stop = [STATUS_LOST, now, silent]
        elif excess.max() > 0:
            joint = int(np.argmax(excess / self._limits))
            stop = [joint, now, torque[joint]]
        if stop is None:
            return EventStatus.Succeeded()
        next_state[7:10] = stop
        return EventStatus.ReachedTermination(self, f"protective stop ({stop_reason(stop)})")
