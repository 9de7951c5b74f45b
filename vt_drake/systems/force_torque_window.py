"""ForceTorqueWindow: the wrist F/T window from a sensor's ``lcmt_force_torque`` messages (hardware)."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from vt_drake.systems.force_torque_sensor import oldest_first
from vt_drake.systems.iiwa_status_decoder import checked
from vt_drake.systems.lcm_message import Received


class ForceTorqueWindow(LeafSystem):
    """What ``ForceTorqueSensor`` gives the simulated station, from a wrist sensor's messages: every ``period``
    (and once at initialisation) it samples the newest reading (f, τ about the sensor's tool face S, in S,
    tared: the peg's weight removed, as the cell's calibration does) into a window of the last W samples.

    A reading whose timestamp is the last one's is sampled again (a late sensor repeats its last reading);
    ``ft_age`` says how long ago, by this side's clock, the newest reading arrived (inf: none yet), so that a
    late or missing sensor is seen (``StaleGate``). A reading that is not finite raises a ``MessageError``
    naming the channel.

    | port              | dir | size   | units            | frame |
    |-------------------|-----|--------|------------------|-------|
    | lcmt_force_torque | in  | abstract (``Received`` drake.lcmt_force_torque; timestamp µs) | N, N·m | S |
    | wrench            | out | 6      | N, N·m (f_x f_y f_z τ_x τ_y τ_z), the newest sample | S |
    | window            | out | 6·W    | N, N·m, row-major W×6, oldest row first | S |
    | ft_age            | out | 1      | s (since the newest reading arrived, at a sample; inf: none yet) | — |
    """

    def __init__(self, channel: str, period: float, window: int):
        super().__init__()
        self._channel = channel
        self._size = window
        self._message = self.DeclareAbstractInputPort("lcmt_force_torque", AbstractValue.Make(Received()))
        # [ring (W×6), samples taken, the newest reading's timestamp (s), the time it arrived]
        initial = np.zeros(6 * window + 3)
        initial[-2:] = -1.0, -np.inf
        self.DeclareDiscreteState(initial)
        xd = {self.xd_ticket()}
        self.DeclareVectorOutputPort("wrench", 6, lambda c, out: out.SetFromVector(self.readings(c)[-1]), xd)
        self.DeclareVectorOutputPort(
            "window", 6 * window, lambda c, out: out.SetFromVector(self.readings(c).ravel()), xd
        )
        self.DeclareVectorOutputPort(
            "ft_age", 1, lambda c, out: out.SetAtIndex(0, c.get_time() - self._state(c)[-1]), xd | {self.time_ticket()}
        )
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)  # the reading the episode starts from

    @staticmethod
    def _state(context) -> np.ndarray:
        return context.get_discrete_state_vector().value()

    def readings(self, context) -> np.ndarray:
        """The window (W×6), oldest first."""
        state = self._state(context)
        return oldest_first(state[: 6 * self._size].reshape(self._size, 6), int(state[-3]))

    def _sample(self, context, discrete_state):
        message = self._message.Eval(context).message
        if message is None:
            return EventStatus.DidNothing()  # no reading yet
        reading = checked(
            self._channel,
            "the reading",
            [message.fx, message.fy, message.fz, message.tx, message.ty, message.tz],
            count=6,
        )
        state = discrete_state.get_mutable_value(0)
        count = int(state[-3])
        row = 6 * (count % self._size)
        state[row : row + 6] = reading
        state[-3] = count + 1
        stamp = message.timestamp * 1e-6
        if stamp != state[-2]:
            state[-2:] = stamp, context.get_time()
        return EventStatus.Succeeded()
