"""CartesianImpedance: PD on the peg-tip trajectory plus an orientation hold."""

import math

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem


class CartesianImpedance(LeafSystem):
    """Task-space acceleration command of the peg tip E (spec.md section 2).

    Translation:  a_u = a_des − k_p (x − x_des) − k_v (v − v_des).
    Orientation:  α_u = k_p,rot · θ_err − k_v,rot · ω, where θ_err is the
    rotation vector (axis·angle, world frame) of R_WE_des · R_WEᵀ, which holds
    the peg pointing down at the box's yaw.

    Stateless (direct feedthrough); the operational space controller samples
    it at 200 Hz.

    | port          | dir | size | units                              | frame |
    |---------------|-----|------|------------------------------------|-------|
    | desired_state | in  | 9    | m, m/s, m/s² (x_des, v_des, a_des) | W     |
    | ee_pose       | in  | 7    | m, quaternion wxyz (p_WE, R_WE)    | W     |
    | ee_velocity   | in  | 6    | m/s, rad/s (v_WE, ω_WE)            | W     |
    | acceleration  | out | 6    | rad/s², m/s² (α_u, a_u): Drake's spatial order, angular first | W |
    """

    def __init__(self, kp: float, kv: float, kp_rotation: float, kv_rotation: float, R_WE_desired: RotationMatrix):
        super().__init__()
        self._gains = (kp, kv, kp_rotation, kv_rotation)
        w, x, y, z = RotationMatrix(R_WE_desired).ToQuaternion().wxyz()
        # q_err = q_des ⊗ conj(q) is the quaternion of R_WE_des · R_WEᵀ: the Hamilton product's
        # left-multiplication matrix of q_des, with conj's signs folded into its columns.
        left = np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])
        self._error_map = left * np.array([1.0, -1.0, -1.0, -1.0])
        self._desired = self.DeclareVectorInputPort("desired_state", 9)
        self._pose = self.DeclareVectorInputPort("ee_pose", 7)
        self._velocity = self.DeclareVectorInputPort("ee_velocity", 6)
        self.DeclareVectorOutputPort("acceleration", 6, self._calc)

    def compute(self, desired, pose, velocity) -> np.ndarray:
        """The closed form, on plain arrays (see the class docstring)."""
        kp, kv, kp_rot, kv_rot = self._gains
        x_des, v_des, a_des = np.reshape(desired, (3, 3))
        x, v, omega = pose[:3], velocity[:3], velocity[3:]
        a_u = a_des - kp * (x - x_des) - kv * (v - v_des)
        q_error = self._error_map @ pose[3:]
        if q_error[0] < 0:  # q and −q are one rotation: take the short way round (angle ≤ π)
            q_error = -q_error
        w, v = q_error[0], q_error[1:]
        sin_half = math.sqrt(v @ v)  # |q| cancels out of the angle and of the axis
        theta_error = v * (2.0 * math.atan2(sin_half, w) / sin_half) if sin_half > 1e-12 else 2.0 * v / w
        alpha_u = kp_rot * theta_error - kv_rot * omega
        return np.concatenate([alpha_u, a_u])

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(
            self.compute(self._desired.Eval(context), self._pose.Eval(context), self._velocity.Eval(context))
        )
