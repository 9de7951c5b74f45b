"""CartesianImpedance: PD on the peg-tip trajectory plus an orientation hold."""

import math

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem


class CartesianImpedance(LeafSystem):
    """Task-space acceleration command of the peg tip E (spec.md section 2).

    Translation, per axis i with position error e_i = x_i − x_des,i:
        a_u,i = a_des,i − k_p e_i − k_v (v_i − v_des,i)      if |e_i| ≤ e_max
        a_u,i = −k_p e_max sign(e_i) − k_v v_i                otherwise,
    e_max = ``max_position_error``. In free space the tracking error stays far
    below e_max and this is the paper's law. When contact blocks the motion
    along an axis, the reference runs on behind the surface; that axis then
    becomes a saturated spring with plain damping, so the press force along it
    is bounded by about Λ k_p e_max (≈ 20 N down at the defaults) whatever the
    target and the reference's velocity, while the other axes keep their full
    stiffness. (A limit on the error's norm would weaken the lateral spring
    under a press, and the peg would slide.)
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
    | blocked       | out | 6    | rad/s², m/s² (0, a_u,i on the saturated axes, 0 elsewhere) | W |
    """

    def __init__(
        self,
        kp: float,
        kv: float,
        kp_rotation: float,
        kv_rotation: float,
        R_WE_desired: RotationMatrix,
        max_position_error: float = np.inf,
    ):
        super().__init__()
        self._gains = (kp, kv, kp_rotation, kv_rotation)
        self._max_error = max_position_error
        w, x, y, z = RotationMatrix(R_WE_desired).ToQuaternion().wxyz()
        # q_err = q_des ⊗ conj(q) is the quaternion of R_WE_des · R_WEᵀ: the Hamilton product's
        # left-multiplication matrix of q_des, with conj's signs folded into its columns.
        left = np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])
        self._error_map = left * np.array([1.0, -1.0, -1.0, -1.0])
        self._desired = self.DeclareVectorInputPort("desired_state", 9)
        self._pose = self.DeclareVectorInputPort("ee_pose", 7)
        self._velocity = self.DeclareVectorInputPort("ee_velocity", 6)
        self._acceleration = self.DeclareVectorOutputPort("acceleration", 6, self._calc)
        self.DeclareVectorOutputPort("blocked", 6, self._calc_blocked)

    def blocked_axes(self, desired, pose) -> np.ndarray:
        """(3,) bool: the translational axes whose error exceeds ``max_position_error`` (held by contact)."""
        return np.abs(pose[:3] - desired[:3]) > self._max_error

    def compute(self, desired, pose, velocity) -> np.ndarray:
        """The closed form, on plain arrays (see the class docstring)."""
        kp, kv, kp_rot, kv_rot = self._gains
        x_des, v_des, a_des = np.reshape(desired, (3, 3))
        x, v, omega = pose[:3], velocity[:3], velocity[3:]
        error = x - x_des
        a_u = np.where(
            self.blocked_axes(desired, pose),
            -kp * np.copysign(self._max_error, error) - kv * v,
            a_des - kp * error - kv * (v - v_des),
        )
        q_error = self._error_map @ pose[3:]
        if q_error[0] < 0:  # q and −q are one rotation: take the short way round (angle ≤ π)
            q_error = -q_error
        w, v = q_error[0], q_error[1:]
        sin_half = math.sqrt(v @ v)  # |q| cancels out of the angle and of the axis
        theta_error = v * (2.0 * math.atan2(sin_half, w) / sin_half) if sin_half > 1e-12 else 2.0 * v / w
        alpha_u = kp_rot * theta_error - kv_rot * omega
        return np.concatenate([alpha_u, a_u])

    def _calc_blocked(self, context, output: BasicVector):
        blocked = self.blocked_axes(self._desired.Eval(context), self._pose.Eval(context))
        a_u = self._acceleration.Eval(context)  # cached: the OSC reads both ports
        output.SetFromVector(np.concatenate([np.zeros(3), np.where(blocked, a_u[3:], 0.0)]))

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(
            self.compute(self._desired.Eval(context), self._pose.Eval(context), self._velocity.Eval(context))
        )
