"""The scripted heuristic: reach above the hole, descend to contact, search, insert."""

import enum

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix

from vt_drake.policies.base import PolicySystem


class Phase(enum.IntEnum):
    REACH = 0  # move above the hole's centre at the hover height
    DESCEND = 1  # go straight down, pushing through the hole
    SEARCH = 2  # on the surface: spiral around the believed centre while pressing


class HeuristicPolicy(PolicySystem):
    """Privileged scripted policy (knows the hole pose; feels contact through F/T).

    Works in the hole frame H on s = p_HE (``task.peg_in_hole``) and turns the
    displacement into W with R_WH = R_WE R_HEᵀ. REACH drives s to
    (0, 0, hover), commanding ``gain`` of the remaining error per step so it
    arrives without overshoot; DESCEND pushes down ``push`` m per step,
    holding s_xy at 0;
    if the wrench reads contact (|f| > ``contact_force``) while the tip is
    still above ``−entry_depth``, the peg is on the surface: SEARCH presses
    down while the xy target walks a spiral around the centre (radius growing
    ``spiral_growth`` m per step, up to ``spiral_max``) until the tip drops in.
    Below ``−entry_depth`` it only pushes down and lets the hole's walls guide it.

    | port             | dir | size | units                           | frame |
    |------------------|-----|------|---------------------------------|-------|
    | task.peg_in_hole | in  | 7    | m, quaternion wxyz (p_HE, R_HE) | H     |
    | robot.ee_pose    | in  | 7    | m, quaternion wxyz (p_WE, R_WE) | W     |
    | ft.wrench        | in  | 6    | N, N·m                          | S     |
    | action           | out | 3    | m (Δx per step)                 | W     |

    State: [phase, search step count].
    """

    hover = 0.015  # m above the rim
    aligned = 0.0005  # m: xy error that counts as above the centre
    gain = 0.5  # share of the remaining error commanded per step (no overshoot)
    push = 0.003  # m per step downwards
    contact_force = 4.0  # N
    entry_depth = 0.003  # m below the rim: the tip is in the hole
    spiral_growth = 0.00005  # m per step
    spiral_max = 0.008  # m
    spiral_turn = 0.6  # rad per step

    def __init__(self, scenario, belief_error=(0.0, 0.0)):
        """``belief_error``: offset (m, in H's xy) of the hole centre the policy believes in;
        zero is the exact privileged pose, a few mm makes it land on the rim and search."""
        super().__init__(scenario.control.policy_period)
        self._belief = np.asarray(belief_error, dtype=float)
        self._max = scenario.control.max_action
        self._s = self.DeclareVectorInputPort("task.peg_in_hole", 7)
        self._pose = self.DeclareVectorInputPort("robot.ee_pose", 7)
        self._wrench = self.DeclareVectorInputPort("ft.wrench", 6)
        self._memory = self.DeclareDiscreteState(2)

    def memory(self, context) -> tuple[Phase, int]:
        """(phase, search step count) in this policy's part of ``context``."""
        phase, steps = context.get_discrete_state(self._memory).value()
        return Phase(int(phase)), int(steps)

    def act(self, context, state):
        X = self._s.Eval(context)
        s = X[:3] - [*self._belief, 0.0]  # relative to the believed centre
        R_WE = RotationMatrix(Quaternion(self._pose.Eval(context)[3:]))
        R_HE = RotationMatrix(Quaternion(X[3:]))
        R_WH = R_WE @ R_HE.inverse()
        force = np.linalg.norm(self._wrench.Eval(context)[:3])
        phase, steps = context.get_discrete_state(self._memory).value()
        phase = Phase(int(phase))

        if phase == Phase.REACH:
            goal = np.array([0.0, 0.0, self.hover])
            if np.hypot(*s[:2]) < self.aligned and abs(s[2] - self.hover) < 0.002:
                phase = Phase.DESCEND
            delta = self.gain * (goal - s)
        else:
            if phase == Phase.DESCEND and force > self.contact_force and s[2] > -self.entry_depth:
                phase = Phase.SEARCH
            if phase == Phase.SEARCH and s[2] < -self.entry_depth:
                phase = Phase.DESCEND
            center = np.zeros(2)
            if phase == Phase.SEARCH:
                steps += 1
                radius = min(self.spiral_growth * steps, self.spiral_max)
                center = radius * np.array([np.cos(self.spiral_turn * steps), np.sin(self.spiral_turn * steps)])
            lateral = self.gain * (center - s[:2])
            if s[2] < -self.entry_depth:
                lateral = np.zeros(2)  # in the hole: its walls guide the peg, the belief may be off
            delta = np.array([*lateral, -self.push])

        state.get_mutable_discrete_state(self._memory).SetFromVector([float(phase), steps])
        return np.clip(R_WH @ delta, -self._max, self._max)
