"""ForceTorqueEncoder: a wrench as the ``lcmt_force_torque`` a wrist sensor publishes (the simulated driver)."""

from drake import lcmt_force_torque
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem


class ForceTorqueEncoder(LeafSystem):
    """The F/T reading as a sensor's message, stamped with the time (µs) it is evaluated at.

    | port              | dir | size | units                          | frame |
    |-------------------|-----|------|--------------------------------|-------|
    | wrench            | in  | 6    | N, N·m (f_x f_y f_z τ_x τ_y τ_z) | S   |
    | lcmt_force_torque | out | abstract (drake.lcmt_force_torque; timestamp µs) | N, N·m | S |
    """

    def __init__(self):
        super().__init__()
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        self.DeclareAbstractOutputPort("lcmt_force_torque", lambda: AbstractValue.Make(lcmt_force_torque()), self._calc)

    def _calc(self, context, output):
        message = lcmt_force_torque()
        message.timestamp = round(context.get_time() * 1e6)
        message.fx, message.fy, message.fz, message.tx, message.ty, message.tz = map(float, self._wrench.Eval(context))
        output.set_value(message)
