"""CalibratedHole: the peg tip in the hole frame from the arm's kinematics and a calibrated hole pose."""

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

from vt_drake.systems.proprioception import quaternion_near


class CalibratedHole(LeafSystem):
    """X_HE = X_WH⁻¹ X_WE with X_WH the hole frame as a cell calibrates it (``p_WH``, the rim's centre, and the
    box's yaw): what the simulated station's ``task.peg_in_hole`` gives from the plant's poses, for a policy
    told the hole (the heuristic) on hardware. The quaternion takes the sign nearest ``R_HE_reference``.
    p_WH is a numeric parameter of the Context (``set_hole``: a cell calibrated again, or a simulated
    episode's sampled box), the yaw fixed.

    | port        | dir | size | units                          | frame |
    |-------------|-----|------|--------------------------------|-------|
    | ee_pose     | in  | 7    | m, quaternion wxyz (p_WE, R_WE) | W    |
    | peg_in_hole | out | 7    | m, quaternion wxyz (p_HE, R_HE) | H    |
    """

    def __init__(self, p_WH, yaw: float, R_HE_reference: RotationMatrix):
        super().__init__()
        self._R_WH = RotationMatrix.MakeZRotation(yaw)
        self._p_WH = self.DeclareNumericParameter(BasicVector(np.asarray(p_WH, dtype=float)))
        self._q_reference = R_HE_reference.ToQuaternion().wxyz()
        self._pose = self.DeclareVectorInputPort("ee_pose", 7)
        self.DeclareVectorOutputPort("peg_in_hole", 7, self._calc)

    def _calc(self, context, output):
        pose = self._pose.Eval(context)
        X_HW = RigidTransform(self._R_WH, context.get_numeric_parameter(self._p_WH).value()).inverse()
        X_HE = X_HW @ RigidTransform(Quaternion(pose[3:] / np.linalg.norm(pose[3:])), pose[:3])
        output.SetFromVector(np.concatenate([X_HE.translation(), quaternion_near(X_HE.rotation(), self._q_reference)]))

    def set_hole(self, context, p_WH) -> None:
        """Calibrates the hole's position (m, W) in ``context`` (this system's)."""
        context.get_mutable_numeric_parameter(self._p_WH).SetFromVector(np.asarray(p_WH, dtype=float))
