"""OperationalSpaceController: task-space accelerations -> joint torques (ours; Drake has none)."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import EventStatus, LeafSystem, ValueProducer


class OperationalSpaceController(LeafSystem):
    """Dynamically consistent operational space control (Khatib 1987) of frame E.

    With M(q) the arm's mass matrix (reflected rotor inertia included), J the
    6×7 spatial-velocity Jacobian of E in W (angular rows first), J̇v the bias
    spatial acceleration, C(q,v)v the Coriolis term and τ_g the gravity
    generalized force:

        Λ  = (J M⁻¹ Jᵀ)⁻¹                     task-space inertia
        F  = Λ (a_u − J̇v)                     so that J v̇ + J̇v = a_u
        J̄  = M⁻¹ Jᵀ Λ,   N = I − J̄ J          dynamically consistent nullspace
        τ₀ = k_p,null (q_nominal − q) − k_v,null v
        τ  = Jᵀ F + C(q,v)v − τ_g + Nᵀ τ₀,    clipped to the effort limits.

    The nullspace term produces no task-space acceleration: J M⁻¹ Nᵀ = 0.
    The torque is discrete state, recomputed every ``period`` (200 Hz) and held
    in between (zero-order hold); an initialisation event computes the first
    command so the arm does not sag for one period.

    ``plant`` is the controller's own model (arm, F/T sensor and peg welded,
    no environment); a scratch plant Context lives in this system's cache.

    | port         | dir | size | units                            | frame |
    |--------------|-----|------|----------------------------------|-------|
    | joint_state  | in  | 14   | rad, rad/s (q, v)                | joints |
    | acceleration | in  | 6    | rad/s², m/s² (α_u, a_u)          | W, of E |
    | torque       | out | 7    | N·m                              | joints |
    """

    def __init__(self, plant, frame_E, period: float, q_nominal, kp_nullspace: float, kv_nullspace: float):
        super().__init__()
        self._plant = plant
        self._frame_E = frame_E
        self._q_nominal = np.asarray(q_nominal, dtype=float)
        self._kp_null, self._kv_null = kp_nullspace, kv_nullspace
        n = plant.num_velocities()
        self._effort = np.array([plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()])
        self._state = self.DeclareVectorInputPort("joint_state", 2 * n)
        self._acceleration = self.DeclareVectorInputPort("acceleration", 6)
        self._plant_context = self.DeclareCacheEntry(
            "controller plant context",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                calc=lambda context, value: plant.SetPositionsAndVelocities(
                    value.get_mutable_value(), self._state.Eval(context)
                ),
            ),
            {self._state.ticket()},
        )
        self._torque = self.DeclareDiscreteState(n)
        self.DeclareStateOutputPort("torque", self._torque)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def terms(self, context):
        """(M, J, J̇v, Cv, τ_g) at the sampled joint state."""
        plant, ctx = self._plant, self._plant_context.Eval(context)
        world = plant.world_frame()
        M = plant.CalcMassMatrix(ctx)
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self._frame_E, np.zeros(3), world, world)
        Jdot_v = plant.CalcBiasSpatialAcceleration(
            ctx, JacobianWrtVariable.kV, self._frame_E, np.zeros(3), world, world
        ).get_coeffs()
        return M, J, Jdot_v, plant.CalcBiasTerm(ctx), plant.CalcGravityGeneralizedForces(ctx)

    def compute(self, context, nullspace: bool = True) -> np.ndarray:
        """The torque law of the class docstring, at the context's inputs.

        Evaluated as τ = Jᵀ Λ (a_u − J̇v − J M⁻¹ τ₀) + Cv − τ_g + τ₀, which is the same law
        (Nᵀ τ₀ = τ₀ − Jᵀ Λ J M⁻¹ τ₀) with one solve against M and one against Λ⁻¹, no inverse.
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
        tau = J.T @ np.linalg.solve(J_M_inv[:, :6], a_u - Jdot_v - J_M_inv[:, 6]) + Cv - tau_g + tau0
        return np.clip(tau, -self._effort, self._effort)

    def _update(self, context, discrete_state):
        discrete_state.set_value(self._torque, self.compute(context))
        return EventStatus.Succeeded()
