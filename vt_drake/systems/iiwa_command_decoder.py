"""IiwaCommandDecoder: the simulated driver's torque command from an ``lcmt_iiwa_command``, with its expiry."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from vt_drake.systems.iiwa_status_decoder import NUM_JOINTS, checked
from vt_drake.systems.lcm_message import MessageError, Received


class IiwaCommandDecoder(LeafSystem):
    """The torque a torque-only driver applies on top of its gravity compensation: the newest command's
    ``joint_torque``, or zero when there is none yet or it has expired.

    A command answers a status: its ``utime`` is that status's (the driver's clock). It expires ``timeout``
    seconds after that time (the driver's 50 ms): from then the driver commands zero torque (gravity
    compensation alone) until a fresh command arrives, and ``expired`` reads 1. A command with a joint count
    other than 7 (or 0: Drake's torque-only sender, no positions), without 7 torques, or with a value (a
    torque, or a position the driver would pass on to the cabinet) that is not finite raises a
    ``MessageError`` naming the channel and the field (the driver applies nothing from it).

    | port              | dir | size     | units                       | frame  |
    |-------------------|-----|----------|-----------------------------|--------|
    | lcmt_iiwa_command | in  | abstract (``Received`` drake.lcmt_iiwa_command) | — | — |
    | torque            | out | 7        | N·m (commanded, gravity not included) | joints |
    | expired           | out | 1        | — (1: a command arrived and has expired) | — |
    """

    def __init__(self, channel: str, timeout: float):
        super().__init__()
        self._channel = channel
        self._timeout = timeout
        self._message = self.DeclareAbstractInputPort("lcmt_iiwa_command", AbstractValue.Make(Received()))
        self.DeclareVectorOutputPort("torque", NUM_JOINTS, self._calc_torque)
        self.DeclareVectorOutputPort("expired", 1, self._calc_expired)

    def _command(self, context):
        """(torque, expired): the newest command's torque, None before the first."""
        command = self._message.Eval(context).message
        if command is None:
            return None, False
        if command.num_joints not in (0, NUM_JOINTS):
            raise MessageError(f"{self._channel}: num_joints {command.num_joints}, the iiwa has {NUM_JOINTS}")
        if command.num_torques != NUM_JOINTS:
            raise MessageError(f"{self._channel}: num_torques {command.num_torques}: a torque-only driver needs 7")
        if command.num_joints:
            checked(self._channel, "joint_position", command.joint_position)
        torque = checked(self._channel, "joint_torque", command.joint_torque)
        expired = context.get_time() - command.utime * 1e-6 > self._timeout + 1e-9
        return torque, expired

    def _calc_torque(self, context, output):
        torque, expired = self._command(context)
        output.SetFromVector(np.zeros(NUM_JOINTS) if torque is None or expired else torque)

    def _calc_expired(self, context, output):
        output.SetAtIndex(0, float(self._command(context)[1]))
