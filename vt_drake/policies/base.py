"""PolicySystem: the sampling contract every 20 Hz policy shares."""

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem


class PolicySystem(LeafSystem):
    """Base class: the action is discrete state, decided every policy period.

    The decision is a periodic *unrestricted* update at t_k = k·period, which
    Drake applies before the discrete updates of the same instant, so the
    trajectory interpolator starts its segment at t_k from this action, and
    the action reflects the observations at t_k. Between steps the action is
    held. Subclasses implement ``act(context, state) -> Δx`` and may update
    their own state in it.

    | port   | dir | size | units               | frame |
    |--------|-----|------|---------------------|-------|
    | action | out | 3    | m (Δx per step)     | W     |
    """

    def __init__(self, period: float):
        super().__init__()
        self._period = period
        self._action_state = self.DeclareDiscreteState(3)
        self.DeclareStateOutputPort("action", self._action_state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._step)

    def act(self, context, state) -> np.ndarray:
        raise NotImplementedError

    def _step(self, context, state):
        action = self.act(context, state)
        state.get_mutable_discrete_state(self._action_state).SetFromVector(action)
        return EventStatus.Succeeded()


class ActionSequencePolicy(PolicySystem):
    """Commands ``actions[k]`` at policy step k (m, W), then zero: step responses, scripted probes."""

    def __init__(self, period: float, actions):
        super().__init__(period)
        self._actions = np.asarray(actions, dtype=float).reshape(-1, 3)

    def act(self, context, state) -> np.ndarray:
        k = round(context.get_time() / self._period)
        return self._actions[k] if k < len(self._actions) else np.zeros(3)
