"""OperationalSpaceController: task-space accelerations -> joint torques (ours; Drake has none)."""

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import EventStatus, LeafSystem

from vt_drake.systems.plant_cache import declare_plant_context


class OperationalSpaceController(LeafSystem):
    """Dynamically consistent operational space control (Khatib 1987) of frame E.

        With M(q) the arm's mass matrix (reflected rotor inertia included), J the
        6×7 spatial-velocity Jacobian of E in W (angular rows first), J̇v the bias
        spatial acceleration, C(q,v)v the Coriolis term and τ_g the gravity
        generalized force:

            Λ  = (J M⁻¹ Jᵀ)⁻¹                     task-space inertia
            F  = Λ (a_u − J̇v)                     so that J v̇ + J̇v = a_u (the paper's law)
            J̄  = M⁻¹ Jᵀ Λ,   N = I − J̄ J          dynamically consistent nullspace
            τ₀ = k_p,null (q_nominal − q) − k_v,null v
            τ  = Jᵀ F + C(q,v)v − τ_g + Nᵀ τ₀,    clipped to the effort limits.

        The nullspace term produces no task-space acceleration: J M⁻¹ Nᵀ = 0.

    With ``decoupled_feedback``, the axes the impedance reports as blocked
    (input ``blocked``: a_b, the part of a_u on axes whose tracking error is
    saturated, i.e. held by contact) get their force through Λ's diagonal alone:

            F  = Λ (a_u − a_b − J̇v) + diag(Λ) a_b

    Free motion is the paper's law exactly (nothing is blocked there). With the
    full Λ, a push down held by the box top also pushes sideways through Λ's
    off-diagonal terms (Λ_xz/Λ_zz ≈ 0.7 over the box, above the friction
    coefficient, so the peg slid on the box top at about 2 cm/s); along a
    blocked axis there is no acceleration to shape, only a force to apply.
    Using diag(Λ) for all feedback instead is unstable at 200 Hz at the far
    corners of the start box, where Λ⁻¹ diag(Λ) has gains far above 1.
        The torque is discrete state, recomputed every ``period`` (200 Hz) and held
        in between (zero-order hold); an initialisation event computes the first
        command so the arm does not sag for one period.

        ``plant`` is the controller's own model (arm, F/T sensor and peg welded,
        no environment); a scratch plant Context lives in this system's cache.

        | port         | dir | size | units                            | frame |
        |--------------|-----|------|----------------------------------|-------|
        | joint_state  | in  | 14   | rad, rad/s (q, v)                | joints |
        | acceleration | in  | 6    | rad/s², m/s² (α_u, a_u)          | W, of E |
        | blocked      | in  | 6    | rad/s², m/s² (a_b: a_u on the axes held by contact, 0 elsewhere) | W, of E |
        | torque       | out | 7    | N·m                              | joints |
        | saturation   | out | 1    | — (1 − s: share of the task torque cut at a limit) | — |
    """

    def __init__(
        self,
        plant,
        frame_E,
        period: float,
        q_nominal,
        kp_nullspace: float,
        kv_nullspace: float,
        decoupled_feedback: bool = True,
    ):
        super().__init__()
        self._decoupled = decoupled_feedback
        self._plant = plant
        self._frame_E = frame_E
        self._q_nominal = np.asarray(q_nominal, dtype=float)
        self._kp_null, self._kv_null = kp_nullspace, kv_nullspace
        n = plant.num_velocities()
        self._effort = np.array([plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()])
        self._negative_effort = -self._effort
        self._world = plant.world_frame()
        self._origin = np.zeros(3)  # p_EoE: the Jacobian and bias of E's origin
        self._state = self.DeclareVectorInputPort("joint_state", 2 * n)
        self._acceleration = self.DeclareVectorInputPort("acceleration", 6)
        self._blocked = self.DeclareVectorInputPort("blocked", 6)
        self._plant_context = declare_plant_context(self, plant, self._state, "controller plant context")
        self._torque = self.DeclareDiscreteState(n)
        self._saturation = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("torque", self._torque)
        self.DeclareStateOutputPort("saturation", self._saturation)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def terms(self, context):
        """(M, J, J̇v, Cv, τ_g) at the sampled joint state."""
        plant, ctx, world, origin = self._plant, self._plant_context.Eval(context), self._world, self._origin
        M = plant.CalcMassMatrix(ctx)
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self._frame_E, origin, world, world)
        Jdot_v = plant.CalcBiasSpatialAcceleration(
            ctx, JacobianWrtVariable.kV, self._frame_E, origin, world, world
        ).get_coeffs()
        return M, J, Jdot_v, plant.CalcBiasTerm(ctx), plant.CalcGravityGeneralizedForces(ctx)

    def compute(self, context, nullspace: bool = True) -> tuple[np.ndarray, float]:
        """(τ, saturation): the torque law of the class docstring, at the context's inputs.

        The task torque is evaluated as Jᵀ Λ (a − J̇v − J M⁻¹ τ₀) + τ₀, which is Jᵀ F + Nᵀ τ₀
        (Nᵀ τ₀ = τ₀ − Jᵀ Λ J M⁻¹ τ₀), with one solve against M and (paper's law) one against Λ⁻¹.
        """
        M, J, Jdot_v, Cv, tau_g = self.terms(context)
        a_u = self._acceleration.Eval(context)
        state = self._state.Eval(context)
        n = len(Cv)
        if nullspace:
            tau0 = self._kp_null * (self._q_nominal - state[:n]) - self._kv_null * state[n:]
        else:
            tau0 = np.zeros(n)
        M_inv = np.linalg.solve(M, np.column_stack([J.T, tau0]))  # [M⁻¹Jᵀ | M⁻¹τ₀]
        J_M_inv = J @ M_inv  # [Λ⁻¹ | J M⁻¹ τ₀]
        if self._decoupled:
            a_blocked = self._blocked.Eval(context)
            Lambda = np.linalg.inv(J_M_inv[:, :6])
            F = Lambda @ (a_u - a_blocked - Jdot_v - J_M_inv[:, 6]) + Lambda.diagonal() * a_blocked
        else:
            F = np.linalg.solve(J_M_inv[:, :6], a_u - Jdot_v - J_M_inv[:, 6])
        tau_task = J.T @ F + tau0
        scale = self.limit_scale(Cv - tau_g, tau_task)
        return np.clip(Cv - tau_g + scale * tau_task, -self._effort, self._effort), 1.0 - scale

    def limit_scale(self, tau_bias, tau_task) -> float:
        """The largest s ∈ [0, 1] with |τ_bias + s τ_task| ≤ the effort limit on every joint."""
        bound = np.where(tau_task > 0, self._effort - tau_bias, self._negative_effort - tau_bias)
        moved = tau_task != 0  # a joint the task does not move sets no bound
        return min(max(float((bound[moved] / tau_task[moved]).min(initial=1.0)), 0.0), 1.0)

    def _update(self, context, discrete_state):
        tau, saturation = self.compute(context)
        discrete_state.set_value(self._torque, tau)
        discrete_state.set_value(self._saturation, [saturation])
        return EventStatus.Succeeded()
