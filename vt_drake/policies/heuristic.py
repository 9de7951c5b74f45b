"""The scripted heuristic: reach above the hole, descend, search compliantly on the surface, insert."""

import enum

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RotationMatrix
from pydrake.systems.framework import BasicVector

from vt_drake.policies.base import PolicySystem


class Phase(enum.IntEnum):
    REACH = 0  # move above the hole's centre at the hover height
    DESCEND = 1  # go straight down, through the hole to its bottom
    SEARCH = 2  # on the surface: spiral around the believed centre at a constant press force


class HeuristicPolicy(PolicySystem):
    """Privileged scripted policy (knows the hole pose; feels contact through F/T).

    Works in the hole frame H on s = p_HE (``task.peg_in_hole``). The station's
    trajectory generator integrates actions (target += Δx, see
    ``TrajectoryInterpolator``), so the policy keeps its own copy of that target,
    T (in H, state), and each step chooses a setpoint and commands
    Δx = R_WH (setpoint − T), clipped like the station clips actions. (The
    station's anti-windup and workspace bounds on the target are not modelled:
    the heuristic's setpoints stay well inside them.) Its tuning is the
    scenario's ``heuristic`` section (``HeuristicConfig``, saved with every log).

    - REACH: the setpoint walks to (0, 0, hover) above the believed centre, at
      most ``gain`` of the remaining distance per step.
    - DESCEND: the setpoint goes down ``push`` per step (from the lower of T and
      the tip, so a tip that drops ahead of T is not pulled back; a blocked press
      winds T down to the station's ``control.max_lead``, where the OSC's
      ``max_position_error`` bounds the force), slowing to ``approach_push``
      (1 cm/s) once that base is within ``slow_zone`` of the rim or of the
      hole's bottom, so
      touching the box is a gentle contact, not an impact. Its xy is the
      believed centre until a search has begun or the tip is in the hole; then it
      is the tip's own xy, so the walls guide the peg with no lateral push.
    - SEARCH (the wrench reads contact, |f| > ``contact_force``, while the tip is
      above −``entry_depth``: the peg is on the surface): the setpoint's height
      moves by ``force_gain`` per newton of press-force error (the F/T reading
      against ``press_force``), so the force settles where asked whatever the
      surface's height, while its xy walks a spiral around the believed centre
      (``spiral_pitch`` between turns, at ``spiral_speed`` per step, out to
      ``spiral_max``; ``search``: by its step count, from the target's offset, or
      from the arm nearest that offset). The pitch is below the hole's play, and the speed slow
      enough for the pressed peg to drop in as it passes. The search ends when
      the press gives way (the peg drops into the hole) or the tip is below
      −``entry_depth``: back to DESCEND.

    | port             | dir | size | units                           | frame |
    |------------------|-----|------|---------------------------------|-------|
    | task.peg_in_hole | in  | 7    | m, quaternion wxyz (p_HE, R_HE) | H     |
    | robot.ee_pose    | in  | 7    | m, quaternion wxyz (p_WE, R_WE) | W     |
    | ft.wrench        | in  | 6    | N, N·m                          | S     |
    | control.target   | in  | 3    | m (only with ``follow_target``) | W     |
    | action           | out | 3    | m (Δx per step)                 | W     |

    With ``follow_target`` T is read from the station instead (``control.target``, the trajectory
    generator's target in W, moved into H): so the heuristic can label the steps of another policy
    that drives the station (``rl.env``'s ``expert="labels"``: what it would command there); then the
    descent may also begin below the hover point, once within ``label_aligned`` of the believed centre.

    State: [phase, search step count, started, T (3, m, H)]. Parameter: the belief error (2, m, H).
    """

    def __init__(self, scenario, belief_error=(0.0, 0.0), follow_target: bool = False):
        """``belief_error``: offset (m, in H's xy) of the hole centre the policy believes in;
        zero is the exact privileged pose, a few mm makes it land on the rim and search."""
        super().__init__(scenario.control.policy_period)
        self._config = scenario.heuristic
        self._depth = scenario.box.hole_depth
        self._belief = self.DeclareNumericParameter(BasicVector(np.asarray(belief_error, dtype=float)))
        self._max = scenario.control.max_action
        self._s = self.DeclareVectorInputPort("task.peg_in_hole", 7)
        self._pose = self.DeclareVectorInputPort("robot.ee_pose", 7)
        self._wrench = self.DeclareVectorInputPort("ft.wrench", 6)
        self._memory = self.DeclareDiscreteState(6)
        self._target = self.DeclareVectorInputPort("control.target", 3) if follow_target else None

    def set_belief_error(self, root_context, belief_error) -> None:
        """Sets the believed centre's offset (m, H's xy) of one episode (after ``ClosedLoop.reset``, which
        restores the constructor's): one loop serves episodes of any belief."""
        context = self.GetMyMutableContextFromRoot(root_context)
        context.get_mutable_numeric_parameter(self._belief).SetFromVector(np.asarray(belief_error, dtype=float))

    def memory(self, context) -> tuple[Phase, int]:
        """(phase, search step count) in this policy's part of ``context``."""
        phase, steps = context.get_discrete_state(self._memory).value()[:2]
        return Phase(int(phase)), int(steps)

    def spiral(self, steps: int) -> np.ndarray:
        """The search's xy point (m, about the believed centre) after ``steps`` search steps.

        An Archimedean spiral r = b θ (b = pitch / 2π) walked at a constant speed v: its arc
        length after angle θ is about b θ² / 2, so θ = √(2 v k / b) after k steps.
        """
        c = self._config
        b = c.spiral_pitch / (2 * np.pi)
        theta = np.sqrt(2 * c.spiral_speed * steps / b)
        return min(b * theta, c.spiral_max) * np.array([np.cos(theta), np.sin(theta)])

    def spiral_from(self, offset) -> np.ndarray:
        """The search's next xy point (m, about the believed centre) from the ``offset`` of the command's
        target T from it (``search: offset``; a student observes T as the tip plus the command's lead):
        turned about the centre by v / r and moved out by b v / r (b = pitch / 2π, v the speed), so that any
        offset walks the Archimedean spiral r = b θ at about v a step, whatever the steps before; an offset
        inside radius b starts at b. (The tip's own offset would not do: pressed on the surface it lags its
        target, and a spiral stepped from where it lags walks out past the hole.)"""
        c = self._config
        b = c.spiral_pitch / (2 * np.pi)
        r = max(float(np.hypot(offset[0], offset[1])), b)
        theta = float(np.arctan2(offset[1], offset[0])) + c.spiral_speed / r
        return min(r + b * c.spiral_speed / r, c.spiral_max) * np.array([np.cos(theta), np.sin(theta)])

    def spiral_arm(self, offset) -> np.ndarray:
        """The search's next xy point (m, about the believed centre) from the spiral's arm nearest the
        ``offset`` of the command's target T (``search: arm``): the arm of r = b θ through the offset's angle φ
        at θ = φ + 2π k, k the nearest turn (θ ≥ 0), stepped on by v / max(b θ, b) along the spiral. The point
        depends on the offset's angle and turn only: an offset off its arm by under half the pitch gives the
        same next point, so an imitating student's small radial bias is undone each step instead of adding up
        (against ``spiral_from``, where a bias of b v / r a step, 0.013 mm at 3 mm, stops the spiral's growth)."""
        c = self._config
        b = c.spiral_pitch / (2 * np.pi)
        phi = float(np.arctan2(offset[1], offset[0])) % (2 * np.pi)
        turn = max(round((float(np.hypot(offset[0], offset[1])) / b - phi) / (2 * np.pi)), 0)
        theta = phi + 2 * np.pi * turn
        theta += c.spiral_speed / max(b * theta, b)
        return min(b * theta, c.spiral_max) * np.array([np.cos(theta), np.sin(theta)])

    def _descent(self, z: float) -> float:
        """Downward step (m) from height z (H): slow near the rim and near the bottom.

        z is the target's height, not the tip's: the tip follows the target with a lag of
        about a step, so a zone judged by the tip would be entered at full speed."""
        c = self._config
        near_rim = -c.slow_zone < z < c.slow_zone
        near_bottom = z < -(self._depth - c.slow_zone)
        return c.approach_push if near_rim or near_bottom else c.push

    def act(self, context, state):
        c = self._config
        X = self._s.Eval(context)
        s = X[:3]
        R_WE = RotationMatrix(Quaternion(self._pose.Eval(context)[3:]))
        R_WH = R_WE @ RotationMatrix(Quaternion(X[3:])).inverse()
        wrench = self._wrench.Eval(context)
        memory = context.get_discrete_state(self._memory).value()
        phase, steps = Phase(int(memory[0])), int(memory[1])
        target = memory[3:].copy() if memory[2] else s.copy()  # the generator starts at the tip
        if self._target is not None:  # p_WT − p_WH in H, with p_WH = p_WE − R_WH s
            p_WE = self._pose.Eval(context)[:3]
            target = R_WH.inverse() @ (self._target.Eval(context) - p_WE) + s
        centre = np.array([*context.get_numeric_parameter(self._belief).value(), 0.0])

        if phase == Phase.REACH:
            goal = centre + [0.0, 0.0, c.hover]
            setpoint = target + c.gain * (goal - target)
            # Labelling another policy's steps, the descent may begin anywhere below the hover point too:
            # a policy that does not stop at the hover height would otherwise be told to climb back to it.
            labelling = self._target is not None
            height = s[2] - goal[2] if labelling else abs(s[2] - goal[2])
            if np.hypot(*(s - goal)[:2]) < (c.label_aligned if labelling else c.aligned) and height < 0.002:
                phase = Phase.DESCEND
        else:
            above = s[2] > -c.entry_depth
            touching = np.linalg.norm(wrench[:3]) > c.contact_force
            if phase == Phase.DESCEND and above and touching:
                phase = Phase.SEARCH
            elif phase == Phase.SEARCH and (not above or not touching):
                phase = Phase.DESCEND  # in the hole, or the surface gave way under the press
            if phase == Phase.SEARCH:
                steps += 1
                press = -wrench[2]  # pressing the tip down reads negative f_z in S
                if c.search == "clock":
                    point = self.spiral(steps)
                else:
                    step_from = self.spiral_from if c.search == "offset" else self.spiral_arm
                    point = step_from(target[:2] - centre[:2])
                setpoint = centre + [*point, 0.0]
                setpoint[2] = target[2] - c.force_gain * (c.press_force - press)
            else:
                guided = steps > 0 or not above  # a search found the hole, or the tip is in it
                base = min(target[2], s[2])  # the lower: a tip that drops ahead of T is not pulled back
                setpoint = np.array([*(s[:2] if guided else centre[:2]), base - self._descent(base)])

        action = np.clip(R_WH @ (setpoint - target), -self._max, self._max)
        target = target + R_WH.inverse() @ action
        state.get_mutable_discrete_state(self._memory).SetFromVector([float(phase), steps, 1.0, *target])
        return action
