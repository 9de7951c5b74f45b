"""IiwaStatusDecoder: the joint state and external torques of an ``lcmt_iiwa_status``, checked."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from vt_drake.systems.lcm_message import MessageError, Received

NUM_JOINTS = 7


def checked(channel: str, field: str, values, count: int = NUM_JOINTS) -> np.ndarray:
    """``values`` as an array of ``count`` finite numbers, or a ``MessageError`` naming ``channel`` and ``field``."""
    array = np.asarray(values, dtype=float)
    if array.shape != (count,):
        raise MessageError(f"{channel}: {field} has {array.size} values, the iiwa has {count} joints")
    if not np.isfinite(array).all():
        raise MessageError(f"{channel}: {field} is not finite: {np.round(array, 4).tolist()}")
    return array


class IiwaStatusDecoder(LeafSystem):
    """Decodes the driver's status message (as the Python LCM type: Drake's C++ IiwaStatusReceiver aborts the
    process on a wrong joint count) and refuses one that the controllers may not act on.

    Every output is computed from the newest message, and each raises a ``MessageError`` naming the channel and
    the field when the message has a joint count other than 7 or a value that is not finite: whatever reads a
    bad status (the OSC, the command it would send) stops with it, and nothing computed from it is sent.
    Before the first message ``status_time`` reads −1 and the joint state is zero.

    | port             | dir | size     | units                       | frame  |
    |------------------|-----|----------|-----------------------------|--------|
    | lcmt_iiwa_status | in  | abstract (``Received`` drake.lcmt_iiwa_status) | — | — |
    | joint_state      | out | 14       | rad, rad/s (q measured, v estimated) | joints |
    | torque_external  | out | 7        | N·m (the driver's external-torque estimate) | joints |
    | status_time      | out | 1        | s (the message's utime; −1: none yet) | driver clock |
    """

    def __init__(self, channel: str):
        super().__init__()
        self._channel = channel
        self._message = self.DeclareAbstractInputPort("lcmt_iiwa_status", AbstractValue.Make(Received()))
        self.DeclareVectorOutputPort("joint_state", 2 * NUM_JOINTS, self._calc_state)
        self.DeclareVectorOutputPort("torque_external", NUM_JOINTS, self._calc_external)
        self.DeclareVectorOutputPort("status_time", 1, self._calc_time)

    def _status(self, context):
        """The newest message, None before the first; a wrong joint count raises."""
        message = self._message.Eval(context).message
        if message is None:
            return None
        if message.num_joints != NUM_JOINTS:
            raise MessageError(f"{self._channel}: num_joints {message.num_joints}, the iiwa has {NUM_JOINTS}")
        return message

    def _calc_state(self, context, output):
        status = self._status(context)
        if status is None:
            output.SetFromVector(np.zeros(2 * NUM_JOINTS))
            return
        q = checked(self._channel, "joint_position_measured", status.joint_position_measured)
        v = checked(self._channel, "joint_velocity_estimated", status.joint_velocity_estimated)
        output.SetFromVector(np.concatenate([q, v]))

    def _calc_external(self, context, output):
        status = self._status(context)
        external = np.zeros(NUM_JOINTS) if status is None else status.joint_torque_external
        output.SetFromVector(checked(self._channel, "joint_torque_external", external))

    def _calc_time(self, context, output):
        status = self._status(context)
        output.SetAtIndex(0, -1.0 if status is None else status.utime * 1e-6)
