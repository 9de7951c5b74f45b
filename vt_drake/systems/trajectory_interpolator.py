"""TrajectoryInterpolator: 20 Hz displacement actions -> a smooth, feasible 200 Hz reference."""

import numpy as np
from pydrake.systems.framework import BasicVector, DiscreteValues, EventStatus, LeafSystem


def smoothed_reference(u: float, period: float, x_k, velocities) -> np.ndarray:
    """Position, velocity, acceleration (9,) at u ∈ [0, period] after the policy step t_k.

    The reference is the moving average, over the last n policy periods, of
    the ideal path that moves linearly from each target to the next in one
    period. Its velocity is the moving average of the ideal's piecewise-constant
    velocities ``velocities`` = [v_k, v_{k−1}, …, v_{k−n}] (3 each, m/s):

        v(u) = (u (v_k − v_{k−n}) + T (Σ_{j=1}^{n−1} v_{k−j} + v_{k−n})) / (n T)
        a(u) = (v_k − v_{k−n}) / (n T)
        x(u) = x_k + (u²/2 (v_k − v_{k−n}) + T u (Σ_{j=1}^{n−1} v_{k−j} + v_{k−n})) / (n T)

    so velocity is continuous, acceleration is bounded by the largest change of
    the ideal velocity over n periods divided by n T, and a displacement is
    reached in full n periods after the step that ends it.
    """
    v = np.asarray(velocities).reshape(-1, 3)
    n = len(v) - 1
    jump = v[0] - v[n]
    base = v[1:n].sum(axis=0) + v[n]
    scale = 1.0 / (n * period)
    return np.concatenate(
        [x_k + scale * (0.5 * u * u * jump + period * u * base), scale * (u * jump + period * base), scale * jump]
    )


class TrajectoryInterpolator(LeafSystem):
    """Turns each policy action Δx into a reference the arm can follow (spec.md section 2).

    At every policy step t_k (``policy_period`` T) it reads the action and the
    measured peg-tip position x(t_k), clips each component of Δx to
    ±``max_action``, and moves the target: target_k = target_{k−1} + Δx, so a
    step's unfinished motion carries over (ten 1 cm steps move 10 cm; with the
    paper's x(t_k) + Δx the tip's lag behind a smooth reference would be lost
    at every step). Anti-windup: each component of target_k is kept within
    ±``max_lead`` of x(t_k), so a blocked motion (contact) never builds up an
    unbounded target. The target is then kept inside ``workspace`` ((min, max),
    m, W), the box where the reference's accelerations are within the arm's
    torque budget and above the table: a random walk of actions can neither
    stretch the arm out to its singular reach nor drive the peg into the
    table (it comes to rest on the bound). The ideal path moves linearly from target_{k−1} to
    target_k during [t_k, t_k + T]; the reference (x_des, v_des, a_des) is its
    moving average over the last ``smoothing_steps`` periods
    (``smoothed_reference``). The reference is continuous in position and
    velocity; its acceleration is piecewise constant and bounded by
    2·max_action / (smoothing_steps · T²) per axis (a full reversal). Start and
    target of every segment come from the reference's own state. A non-finite
    action raises an error naming ``action_port_name``.

    The state is discrete: [initialised, t_k, x_des(t_k) (3), target (3), v_k … v_{k−n} (3 each)].
    Policies decide in the unrestricted-update phase of t_k, and Drake applies
    unrestricted updates before discrete ones, so the segment started at t_k
    uses the action computed from the observations at t_k. Until the
    initialisation event has run (e.g. while other initialisation events read
    this output), the reference is the measured position at rest.

    | port          | dir | size | units                              | frame |
    |---------------|-----|------|------------------------------------|-------|
    | action        | in  | 3    | m (Δx per policy step)             | W     |
    | ee_pose       | in  | 7    | m, quaternion wxyz (p_WE, R_WE)    | W     |
    | desired_state | out | 9    | m, m/s, m/s² (x_des, v_des, a_des) | W     |
    | target        | out | 3    | m (the target after the last step) | W     |
    """

    def __init__(
        self,
        policy_period: float,
        max_action: float,
        smoothing_steps: int = 2,
        max_lead: float = 0.03,
        workspace=None,
        action_port_name: str = "action",
    ):
        super().__init__()
        if smoothing_steps < 1:
            raise ValueError("TrajectoryInterpolator: smoothing_steps must be >= 1")
        self._period = policy_period
        self._max_action = max_action
        self._n = smoothing_steps
        self._max_lead = max_lead
        self._workspace = (np.full(3, -np.inf), np.full(3, np.inf)) if workspace is None else np.asarray(workspace)
        self._action_port_name = action_port_name
        self._action = self.DeclareVectorInputPort("action", 3)
        self._ee_pose = self.DeclareVectorInputPort("ee_pose", 7)
        self._state = self.DeclareDiscreteState(8 + 3 * (smoothing_steps + 1))
        self.DeclareVectorOutputPort(
            "desired_state",
            9,
            self._calc_desired,
            prerequisites_of_calc={self.xd_ticket(), self.time_ticket(), self._ee_pose.ticket()},
        )
        self.DeclareVectorOutputPort(
            "target",
            3,
            lambda context, output: output.SetFromVector(self.target(context)),
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(policy_period, 0.0, self._on_policy_step)

    def clip(self, action, time: float) -> np.ndarray:
        """Validates and clips one action (raises on a non-finite value)."""
        action = np.asarray(action, dtype=float)
        if not np.all(np.isfinite(action)):
            raise ValueError(f"{self._action_port_name}: non-finite action {action.tolist()} at t={time:.3f} s")
        return np.clip(action, -self._max_action, self._max_action)

    def target(self, context) -> np.ndarray:
        """The current target (m, W): where the reference comes to rest if no further action moves it."""
        return context.get_discrete_state(self._state).value()[5:8].copy()

    def desired(self, context) -> np.ndarray:
        """x_des, v_des, a_des (9,) at the context's time."""
        state = context.get_discrete_state(self._state).value()
        if state[0] == 0.0:  # not initialised yet: hold the measured position
            return np.concatenate([self._ee_pose.Eval(context)[:3], np.zeros(6)])
        u = min(max(context.get_time() - state[1], 0.0), self._period)
        return smoothed_reference(u, self._period, state[2:5], state[8:])

    def _store(self, discrete_state: DiscreteValues, t_k, x_k, target, velocities):
        discrete_state.set_value(self._state, np.concatenate([[1.0, t_k], x_k, target, np.ravel(velocities)]))

    def _initialize(self, context, discrete_state):
        p = self._ee_pose.Eval(context)[:3]
        self._store(discrete_state, context.get_time(), p, p, np.zeros((self._n + 1, 3)))
        return EventStatus.Succeeded()

    def _on_policy_step(self, context, discrete_state):
        t = context.get_time()
        delta = self.clip(self._action.Eval(context), t)
        x = self._ee_pose.Eval(context)[:3]
        state = context.get_discrete_state(self._state).value()
        previous = state[5:8]
        target = np.clip(np.clip(previous + delta, x - self._max_lead, x + self._max_lead), *self._workspace)
        velocities = np.vstack([(target - previous) / self._period, state[8:].reshape(-1, 3)[:-1]])
        self._store(discrete_state, t, self.desired(context)[:3], target, velocities)
        return EventStatus.Succeeded()

    def _calc_desired(self, context, output: BasicVector):
        output.SetFromVector(self.desired(context))
