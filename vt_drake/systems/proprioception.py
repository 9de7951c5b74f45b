"""Proprioception: the peg tip's pose and velocity from the plant's kinematics."""

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.framework import LeafSystem


def quaternion_near(R: RotationMatrix, q_reference) -> np.ndarray:
    """The quaternion (wxyz) of ``R`` with the sign that puts it in the hemisphere of
    ``q_reference`` (q · q_ref ≥ 0): continuous for every rotation near the reference.
    (Drake's own choice, w ≥ 0, flips at w = 0, and a peg pointing down sits there.)"""
    q = R.ToQuaternion().wxyz()
    return q if q @ q_reference >= 0 else -q


class Proprioception(LeafSystem):
    """End-effector E (the peg tip, fixed in the peg body P at p_PE) in W.

    X_WE = X_WP · X_PE and V_WE is P's spatial velocity shifted to E:
    ω_WE = ω_WP, v_WE = v_WP + ω_WP × (R_WP p_PE).

    The quaternion of R_WE is defined up to sign; the output takes the sign that
    puts it in the hemisphere of ``R_WE_reference`` (q · q_ref ≥ 0), the held
    orientation, so that it is continuous for every pose near it (``quaternion_near``).

    | port                    | dir | size | units                     | frame |
    |-------------------------|-----|------|---------------------------|-------|
    | body_poses              | in  | abstract (plant's per-body RigidTransform) | m | W |
    | body_spatial_velocities | in  | abstract (plant's per-body SpatialVelocity) | m/s, rad/s | W |
    | ee_pose                 | out | 7    | m, quaternion wxyz (p_WE, R_WE; sign: q · q_ref ≥ 0) | W |
    | ee_velocity             | out | 6    | m/s, rad/s (v_WE, ω_WE)   | W     |
    """

    def __init__(self, plant, frame_E, R_WE_reference: RotationMatrix):
        super().__init__()
        self._q_reference = R_WE_reference.ToQuaternion().wxyz()
        self._body = int(frame_E.body().index())
        self._X_PE = frame_E.GetFixedPoseInBodyFrame()
        self._poses = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self._velocities = self.DeclareAbstractInputPort(
            "body_spatial_velocities", plant.get_body_spatial_velocities_output_port().Allocate()
        )
        self.DeclareVectorOutputPort("ee_pose", 7, self._calc_pose)
        self.DeclareVectorOutputPort("ee_velocity", 6, self._calc_velocity)

    def _calc_pose(self, context, output):
        X_WE = self._poses.Eval(context)[self._body] @ self._X_PE
        output.SetFromVector(np.concatenate([X_WE.translation(), quaternion_near(X_WE.rotation(), self._q_reference)]))

    def _calc_velocity(self, context, output):
        R_WP = self._poses.Eval(context)[self._body].rotation()
        V_WE = self._velocities.Eval(context)[self._body].Shift(R_WP @ self._X_PE.translation())
        output.SetFromVector(np.concatenate([V_WE.translational(), V_WE.rotational()]))
