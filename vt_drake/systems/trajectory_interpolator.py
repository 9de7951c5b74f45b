"""TrajectoryInterpolator: 20 Hz displacement actions -> a smooth 200 Hz reference."""

import numpy as np
from pydrake.systems.framework import BasicVector, DiscreteValues, EventStatus, LeafSystem

_NUM_COEFFICIENTS = 6  # quintic


def quintic_coefficients(duration: float, p0, v0, a0, p1) -> np.ndarray:
    """Minimum-jerk segment from (p0, v0, a0) to p1 at rest after ``duration``.

    Returns (3, 6) coefficients c such that p(τ) = Σ_k c[:, k] τ^k for
    τ ∈ [0, duration]. Position, velocity and acceleration match at both
    ends, with zero velocity and acceleration at the end.
    """
    T = duration
    p0, v0, a0, p1 = (np.asarray(x, dtype=float) for x in (p0, v0, a0, p1))
    h = p1 - p0
    c3 = (10 * h - 6 * v0 * T - 1.5 * a0 * T**2) / T**3
    c4 = (-15 * h + 8 * v0 * T + 1.5 * a0 * T**2) / T**4
    c5 = (6 * h - 3 * v0 * T - 0.5 * a0 * T**2) / T**5
    return np.stack([p0, v0, a0 / 2, c3, c4, c5], axis=1)


def evaluate_quintic(coefficients: np.ndarray, tau: float) -> np.ndarray:
    """Position, velocity, acceleration (9,) of a segment at local time τ."""
    t = float(tau)
    t2, t3 = t * t, t * t * t
    basis = np.array(
        [
            [1.0, t, t2, t3, t3 * t, t3 * t2],  # d⁰/dτ⁰ of τ^k
            [0.0, 1.0, 2 * t, 3 * t2, 4 * t3, 5 * t3 * t],  # d/dτ
            [0.0, 0.0, 2.0, 6 * t, 12 * t2, 20 * t3],  # d²/dτ²
        ]
    )
    return (basis @ coefficients.T).ravel()


class TrajectoryInterpolator(LeafSystem):
    """Turns each policy action Δx into a quintic reference for the impedance loop.

    At every policy step t_k (``policy_period``) it reads the action and the
    measured peg-tip position x(t_k), clips each component of Δx to
    ±``max_action``, and starts a new quintic segment from the current
    reference's position, velocity and acceleration to the target
    x(t_k) + Δx, reached at rest at t_k + policy_period and held after that.
    The reference is therefore continuous in position, velocity and
    acceleration across policy steps and arrives exactly at the target. A
    non-finite action raises an error naming ``action_port_name``.

    The segment lives in discrete state (start time and 3×6 coefficients).
    Policies decide in the unrestricted-update phase of t_k, and Drake applies
    unrestricted updates before discrete ones, so the segment started at t_k
    uses the action computed from the observations at t_k (no extra step of
    latency).

    | port          | dir | size | units                              | frame |
    |---------------|-----|------|------------------------------------|-------|
    | action        | in  | 3    | m (Δx per policy step)             | W     |
    | ee_pose       | in  | 7    | m, quaternion wxyz (p_WE, R_WE)    | W     |
    | desired_state | out | 9    | m, m/s, m/s² (x_des, v_des, a_des) | W     |

    An initialisation event starts the reference at the measured position, at
    rest, so a simulation starts without a jump.
    """

    def __init__(self, policy_period: float, max_action: float, action_port_name: str = "action"):
        super().__init__()
        self._period = policy_period
        self._max_action = max_action
        self._action_port_name = action_port_name
        self._action = self.DeclareVectorInputPort("action", 3)
        self._ee_pose = self.DeclareVectorInputPort("ee_pose", 7)
        # [t0, coefficients (3×6, row-major)]
        self._segment = self.DeclareDiscreteState(1 + 3 * _NUM_COEFFICIENTS)
        self.DeclareVectorOutputPort(
            "desired_state",
            9,
            self._calc_desired,
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket()},
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(policy_period, 0.0, self._on_policy_step)

    def clip(self, action, time: float) -> np.ndarray:
        """Validates and clips one action (raises on a non-finite value)."""
        action = np.asarray(action, dtype=float)
        if not np.all(np.isfinite(action)):
            raise ValueError(f"{self._action_port_name}: non-finite action {action.tolist()} at t={time:.3f} s")
        return np.clip(action, -self._max_action, self._max_action)

    def _store(self, discrete_state: DiscreteValues, t0: float, coefficients: np.ndarray):
        discrete_state.set_value(self._segment, np.concatenate([[t0], coefficients.ravel()]))

    def desired(self, context) -> np.ndarray:
        """x_des, v_des, a_des (9,) at the context's time."""
        segment = context.get_discrete_state(self._segment).value()
        coefficients = segment[1:].reshape(3, _NUM_COEFFICIENTS)
        tau = context.get_time() - segment[0]
        if tau >= self._period:
            return np.concatenate([evaluate_quintic(coefficients, self._period)[:3], np.zeros(6)])
        return evaluate_quintic(coefficients, max(tau, 0.0))

    def _initialize(self, context, discrete_state):
        p = self._ee_pose.Eval(context)[:3]
        zero = np.zeros(3)
        self._store(discrete_state, context.get_time(), quintic_coefficients(self._period, p, zero, zero, p))
        return EventStatus.Succeeded()

    def _on_policy_step(self, context, discrete_state):
        t = context.get_time()
        delta = self.clip(self._action.Eval(context), t)
        x = self._ee_pose.Eval(context)[:3]
        reference = self.desired(context)
        coefficients = quintic_coefficients(self._period, *reference.reshape(3, 3), x + delta)
        self._store(discrete_state, t, coefficients)
        return EventStatus.Succeeded()

    def _calc_desired(self, context, output: BasicVector):
        output.SetFromVector(self.desired(context))
